//! Levenberg–Marquardt in log space over the fitted parameters: the loss is a sum of squares
//! and [`super::teacher`] gives its full Jacobian, so Gauss–Newton steps
//! `(JᵀJ + λ diag JᵀJ) δ = −Jᵀr` converge in a few iterations where Adam would need hundreds.
//! `log ρ` is clamped to HOOD's training ranges ([`crate::cloth::MATERIAL_RANGES`]).

// Index loops mirror the matrix equations (Cholesky rows i, columns j, k).
#![allow(clippy::needless_range_loop)]

use super::config::{FitParameter, FitSettings};
use super::teacher::{OneStepData, StepsEvaluation};
use crate::cloth::{MATERIAL_RANGES, Material};
use crate::{Error, Result};
use indicatif::ProgressBar;
use serde::Serialize;

/// One LM iteration.
#[derive(Debug, Clone, Serialize)]
pub struct IterationRecord {
    pub iteration: usize,
    /// RMS one-step vertex error after the iteration, m.
    pub rms: f64,
    /// `[density, μ, λ, k]` after the iteration.
    pub material: [f32; 4],
    /// Damping λ of the accepted step.
    pub damping: f64,
    /// Trial steps evaluated (rejected ones included).
    pub trials: usize,
}

/// The optimiser's outcome.
#[derive(Debug, Clone)]
pub struct Optimum {
    pub material: Material,
    pub history: Vec<IterationRecord>,
    pub start: StepsEvaluation,
    pub end: StepsEvaluation,
    /// Why it stopped.
    pub stop: &'static str,
}

pub(crate) fn log_of(m: &Material) -> [f64; 4] {
    m.to_array().map(|v| (v as f64).ln())
}

pub(crate) fn material_of(log: &[f64; 4]) -> Result<Material> {
    Material::from_array(log.map(|v| v.exp() as f32))
}

/// `log ρ_j` clamped to HOOD's range of parameter `j`.
pub(crate) fn clamp_log(j: usize, v: f64) -> f64 {
    let (lo, hi) = MATERIAL_RANGES[j];
    v.clamp((lo as f64).ln(), (hi as f64).ln())
}

/// Solves the small symmetric positive definite system `a x = b` by Cholesky; `None` if it is
/// not positive definite.
pub(crate) fn solve_spd(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = vec![0.0; n];
    for i in 0..n {
        let s: f64 = (0..i).map(|k| l[i][k] * y[k]).sum();
        y[i] = (b[i] - s) / l[i][i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let s: f64 = (i + 1..n).map(|k| l[k][i] * x[k]).sum();
        x[i] = (y[i] - s) / l[i][i];
    }
    Some(x)
}

/// Minimises the one-step loss over `settings.parameters` from `start`.
pub fn optimise(
    data: &OneStepData,
    start: &Material,
    settings: &FitSettings,
    bar: &ProgressBar,
) -> Result<Optimum> {
    let fitted: Vec<usize> = settings.parameters.iter().map(|p| p.index()).collect();
    let mut log = log_of(start);
    for &j in &fitted {
        log[j] = clamp_log(j, log[j]);
    }
    let mut material = material_of(&log)?;
    let first = data.evaluate(&material, None, true)?;
    let mut current = first.clone();
    let mut damping = settings.damping;
    let mut history = Vec::new();
    let mut stop = "iterations";
    bar.set_message(format!("rms {:.4} mm", current.rms() * 1e3));
    for iteration in 1..=settings.iterations {
        let k = fitted.len();
        let a: Vec<Vec<f64>> = fitted
            .iter()
            .map(|&i| fitted.iter().map(|&j| current.jtj[i][j]).collect())
            .collect();
        let g: Vec<f64> = fitted.iter().map(|&i| current.jtr[i]).collect();
        let scale = (0..k).map(|i| a[i][i]).fold(0.0, f64::max).max(1e-300);
        let mut trials = 0;
        let accepted = loop {
            if trials == 12 {
                break None;
            }
            trials += 1;
            let mut damped = a.clone();
            for (i, row) in damped.iter_mut().enumerate() {
                row[i] += damping * (a[i][i] + 1e-9 * scale);
            }
            let neg_g: Vec<f64> = g.iter().map(|v| -v).collect();
            let Some(mut delta) = solve_spd(&damped, &neg_g) else {
                damping *= 4.0;
                continue;
            };
            let largest = delta.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if largest > settings.max_log_step {
                delta
                    .iter_mut()
                    .for_each(|v| *v *= settings.max_log_step / largest);
            }
            let mut trial_log = log;
            for (d, &j) in delta.iter().zip(&fitted) {
                trial_log[j] = clamp_log(j, log[j] + d);
            }
            if trial_log == log {
                break None;
            }
            let trial_material = material_of(&trial_log)?;
            let trial = data.evaluate(&trial_material, None, true)?;
            if trial.sum_squared < current.sum_squared {
                damping = (damping / 3.0).max(1e-12);
                break Some((trial_log, trial_material, trial));
            }
            damping *= 4.0;
        };
        let Some((new_log, new_material, trial)) = accepted else {
            stop = "no step lowers the loss (converged)";
            break;
        };
        let decrease = (current.sum_squared - trial.sum_squared) / current.sum_squared.max(1e-300);
        log = new_log;
        material = new_material;
        current = trial;
        history.push(IterationRecord {
            iteration,
            rms: current.rms(),
            material: material.to_array(),
            damping,
            trials,
        });
        bar.inc(1);
        bar.set_message(format!("rms {:.4} mm", current.rms() * 1e3));
        if decrease < settings.tolerance {
            stop = "relative decrease below tolerance";
            break;
        }
    }
    if material.validate().is_err() {
        return Err(Error::invalid("fit", "the fitted material is not valid"));
    }
    Ok(Optimum {
        material,
        history,
        start: first,
        end: current,
        stop,
    })
}

/// The parameters in `settings` not fitted, for the report.
pub fn fixed_parameters(settings: &FitSettings) -> Vec<FitParameter> {
    FitParameter::ALL
        .into_iter()
        .filter(|p| !settings.parameters.contains(p))
        .collect()
}
