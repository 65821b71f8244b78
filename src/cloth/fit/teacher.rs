//! The teacher-forced one-step forward model of the fit (PICA §3.4):
//! `p^s_{t+1}(ρ) = x*(p^r_t, p^r_t − p^r_{t−1}, body_t → body_{t+1}; ρ)`, the implicit
//! solver's frame from the reconstructed (or recorded) state, and its Jacobian `∂p^s/∂ log ρ`
//! by the implicit function theorem ([`crate::cloth::solver::sensitivity`]).

use super::config::FitSettings;
use crate::cloth::Material;
use crate::cloth::eval::EvalSequence;
use crate::cloth::solver::{BodyStep, ClothModel, ClothSimulator, SolverConfig, TangentReport};
use crate::{Error, Result};
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

/// The sequence, its garment and the solver settings of the forward model.
#[derive(Debug, Clone)]
pub struct OneStepData {
    model: ClothModel,
    solver: SolverConfig,
    pinned: Vec<usize>,
    frames: Vec<Vec<DVec3>>,
    body_faces: Vec<[usize; 3]>,
    body_frames: Option<Vec<Vec<DVec3>>>,
    /// The frames `t` whose step `t → t+1` is scored.
    steps: Vec<usize>,
}

/// One teacher-forced step's prediction.
#[derive(Debug, Clone)]
pub struct Prediction {
    /// The solver's frame `t + 1`.
    pub positions: Vec<DVec3>,
    /// `∂x/∂ log ρ_j`, when asked for.
    pub tangents: Option<[Vec<DVec3>; 4]>,
    pub converged: bool,
    pub tangent_report: TangentReport,
}

/// The loss `Σ_t Σ_i |p^s_{t+1,i} − p^r_{t+1,i}|²` over the free vertices of the scored steps,
/// with its Gauss–Newton pieces in log space when asked for.
#[derive(Debug, Clone, Serialize)]
pub struct StepsEvaluation {
    pub sum_squared: f64,
    /// Residual vectors summed (steps × free vertices).
    pub residual_count: usize,
    /// RMS vertex error per scored step, m.
    pub step_rms: Vec<f64>,
    /// `JᵀJ` over all four `log ρ_j` (zero without the Jacobian).
    pub jtj: [[f64; 4]; 4],
    /// `Jᵀr`, `r = p^s − p^r`.
    pub jtr: [f64; 4],
    /// Steps the solver did not converge on.
    pub unconverged: usize,
    pub tangents: TangentReport,
}

impl StepsEvaluation {
    /// RMS vertex error over every scored step, m.
    pub fn rms(&self) -> f64 {
        (self.sum_squared / self.residual_count.max(1) as f64).sqrt()
    }
}

/// The velocity (displacement per frame) that an implicit Euler integrator at `substeps`
/// steps per frame carries at frame `t`, from the positions alone: `n (x_t − x_{t−1/n})`, the
/// last substep's displacement scaled to a frame. At one substep that is `x_t − x_{t−1}`
/// exactly; above, `x_{t−1/n}` is read off the quadratic through `x_{t−2}, x_{t−1}, x_t`
/// (Lagrange, `s = −1/n`), which removes the half-frame lag of the plain difference (without
/// it the inertial target, and so the fitted material, is biased by about `a Δt²/2`).
pub fn teacher_velocity(
    older: Option<&[DVec3]>,
    previous: &[DVec3],
    current: &[DVec3],
    substeps: usize,
) -> Vec<DVec3> {
    let Some(older) = older.filter(|_| substeps > 1) else {
        return current.iter().zip(previous).map(|(c, p)| *c - *p).collect();
    };
    let n = substeps as f64;
    let h = 1.0 / n;
    // x(−h) = x_t (1−h)(2−h)/2 + x_{t−1} h(2−h) − x_{t−2} h(1−h)/2.
    let (a, b, c) = (
        (1.0 - h) * (2.0 - h) / 2.0,
        h * (2.0 - h),
        -h * (1.0 - h) / 2.0,
    );
    current
        .iter()
        .zip(previous)
        .zip(older)
        .map(|((x0, x1), x2)| n * (*x0 - (*x0 * a + *x1 * b + *x2 * c)))
        .collect()
}

/// Spreads `max` picks evenly over `candidates` (all of them when `max` is 0 or larger).
pub(crate) fn spread(candidates: &[usize], max: usize) -> Vec<usize> {
    if max == 0 || candidates.len() <= max {
        return candidates.to_vec();
    }
    (0..max)
        .map(|k| candidates[(k * candidates.len() + candidates.len() / (2 * max)) / max])
        .collect()
}

impl OneStepData {
    /// The garment of `sequence` (its rest state, faces and pinned vertices) with the body it
    /// records, the scored steps chosen by `settings`. Errors when the sequence is too short
    /// for one step.
    pub fn new(
        sequence: &EvalSequence,
        solver: SolverConfig,
        settings: &FitSettings,
    ) -> Result<Self> {
        solver.check()?;
        let t = sequence.frame_count();
        let first = settings
            .first_frame
            .max(if solver.substeps > 1 { 2 } else { 1 });
        let candidates: Vec<usize> = (first..t.saturating_sub(1))
            .step_by(settings.frame_step)
            .collect();
        if candidates.is_empty() {
            return Err(Error::invalid(
                "cloth sequence",
                format!(
                    "{t} frames leave no step t → t+1 with t ≥ first_frame = {first} (need at least {} frames)",
                    first + 2
                ),
            ));
        }
        let faces: Vec<[usize; 3]> = sequence
            .cloth_faces
            .iter()
            .map(|f| f.map(|v| v as usize))
            .collect();
        let model = ClothModel::new(
            sequence.rest.clone(),
            faces,
            &Material::default(),
            solver.flat_rest_bending,
        )?;
        let (body_faces, body_frames) = match &sequence.body {
            Some(b) => (
                b.faces.iter().map(|f| f.map(|v| v as usize)).collect(),
                Some(b.frames.clone()),
            ),
            None => (Vec::new(), None),
        };
        Ok(Self {
            model,
            solver,
            pinned: sequence.pinned.iter().map(|&v| v as usize).collect(),
            frames: sequence.cloth.clone(),
            body_faces,
            body_frames,
            steps: spread(&candidates, settings.max_frames),
        })
    }

    /// Keeps only the steps whose frames (`t − 2` or `t − 1` through `t + 1`) are consecutive
    /// in `numbers` (a capture's frame numbers of the sequence's frames); errors if none is
    /// left.
    pub fn consecutive_only(mut self, numbers: &[u32]) -> Result<Self> {
        let back = self.min_frame();
        self.steps
            .retain(|&t| (t - back..=t).all(|k| numbers[k + 1] == numbers[k] + 1));
        if self.steps.is_empty() {
            return Err(Error::invalid(
                "training frames",
                format!(
                    "no {} consecutive frames to score a step on (frames {:?}…): train on consecutive frames",
                    back + 2,
                    &numbers[..numbers.len().min(6)]
                ),
            ));
        }
        Ok(self)
    }

    /// The first frame a step can start from: 1 at one substep, 2 above (the velocity
    /// estimate needs `x(t−2)`).
    fn min_frame(&self) -> usize {
        if self.solver.substeps > 1 { 2 } else { 1 }
    }

    /// The scored frames `t`.
    pub fn steps(&self) -> &[usize] {
        &self.steps
    }

    pub fn vertex_count(&self) -> usize {
        self.model.vertex_count()
    }

    pub fn free_vertex_count(&self) -> usize {
        self.vertex_count() - self.pinned.len()
    }

    pub fn has_body(&self) -> bool {
        self.body_frames.is_some()
    }

    pub fn solver(&self) -> &SolverConfig {
        &self.solver
    }

    fn body_step(&self, t: usize) -> Option<BodyStep<'_>> {
        self.body_frames.as_ref().map(|f| BodyStep {
            faces: &self.body_faces,
            start: &f[t],
            end: &f[t + 1],
        })
    }

    /// The solver's frame `t + 1` from the recorded frames `t − 1`, `t` with `material`, and
    /// `∂x/∂ log ρ` when `tangents` is set.
    pub fn predict(&self, material: &Material, t: usize, tangents: bool) -> Result<Prediction> {
        if t < self.min_frame() || t + 1 >= self.frames.len() {
            return Err(Error::invalid(
                "fit step",
                format!(
                    "frame {t} lacks the {} earlier frames or the next frame it needs",
                    self.min_frame()
                ),
            ));
        }
        let model = self.model.with_material(material)?;
        let mut sim = ClothSimulator::new(model, self.solver.clone(), self.pinned.clone())?;
        let n = self.solver.substeps;
        let older = (n > 1).then(|| self.frames[t - 2].as_slice());
        let velocity = teacher_velocity(older, &self.frames[t - 1], &self.frames[t], n);
        let last_start: Vec<DVec3> = self.frames[t]
            .iter()
            .zip(&velocity)
            .map(|(x, v)| *x - *v / n as f64)
            .collect();
        sim.set_teacher_state(
            &self.frames[t],
            velocity,
            &last_start,
            self.body_step(t - 1),
        )?;
        let pins: Vec<DVec3> = self.pinned.iter().map(|&p| self.frames[t + 1][p]).collect();
        let body = self.body_step(t);
        if tangents {
            let (report, tg) = sim.step_with_tangents(body, Some(&pins))?;
            Ok(Prediction {
                positions: sim.positions().to_vec(),
                tangent_report: tg.report,
                tangents: Some(tg.positions),
                converged: report.converged,
            })
        } else {
            let report = sim.step(body, Some(&pins))?;
            Ok(Prediction {
                positions: sim.positions().to_vec(),
                tangents: None,
                converged: report.converged,
                tangent_report: TangentReport::default(),
            })
        }
    }

    /// The loss over `steps` (default: the scored steps) and, with `jacobian`, `JᵀJ` and `Jᵀr`.
    pub fn evaluate(
        &self,
        material: &Material,
        steps: Option<&[usize]>,
        jacobian: bool,
    ) -> Result<StepsEvaluation> {
        let steps = steps.unwrap_or(&self.steps);
        let mut free = vec![true; self.vertex_count()];
        for &p in &self.pinned {
            free[p] = false;
        }
        let per_step: Vec<Result<StepTerms>> = steps
            .par_iter()
            .map(|&t| {
                let Prediction {
                    positions: x,
                    tangents: tg,
                    converged,
                    tangent_report: report,
                } = self.predict(material, t, jacobian)?;
                let target = &self.frames[t + 1];
                let mut s = StepTerms {
                    converged,
                    report,
                    ..Default::default()
                };
                for i in (0..x.len()).filter(|&i| free[i]) {
                    let r = x[i] - target[i];
                    s.sum_squared += r.length_squared();
                    if let Some(tg) = &tg {
                        for a in 0..4 {
                            s.jtr[a] += tg[a][i].dot(r);
                            for b in 0..4 {
                                s.jtj[a][b] += tg[a][i].dot(tg[b][i]);
                            }
                        }
                    }
                }
                Ok(s)
            })
            .collect();
        let free_count = self.free_vertex_count();
        let mut out = StepsEvaluation {
            sum_squared: 0.0,
            residual_count: steps.len() * free_count,
            step_rms: Vec::with_capacity(steps.len()),
            jtj: [[0.0; 4]; 4],
            jtr: [0.0; 4],
            unconverged: 0,
            tangents: TangentReport::default(),
        };
        for s in per_step {
            let s = s?;
            out.sum_squared += s.sum_squared;
            out.step_rms
                .push((s.sum_squared / free_count.max(1) as f64).sqrt());
            for a in 0..4 {
                out.jtr[a] += s.jtr[a];
                for b in 0..4 {
                    out.jtj[a][b] += s.jtj[a][b];
                }
            }
            out.unconverged += usize::from(!s.converged);
            out.tangents.cg_iterations += s.report.cg_iterations;
            out.tangents.indefinite_substeps += s.report.indefinite_substeps;
            out.tangents.max_relative_residual = out
                .tangents
                .max_relative_residual
                .max(s.report.max_relative_residual);
        }
        if !out.sum_squared.is_finite() {
            return Err(Error::invalid(
                "fit",
                format!(
                    "the one-step loss is not finite at ρ = {:?}",
                    material.to_array()
                ),
            ));
        }
        Ok(out)
    }
}

#[derive(Debug, Default)]
struct StepTerms {
    sum_squared: f64,
    jtj: [[f64; 4]; 4],
    jtr: [f64; 4],
    converged: bool,
    report: TangentReport,
}
