//! Fitting the garment material ρ = (density, μ, λ, k) to a cloth motion (PICA §3.4):
//! `ρ* = argmin_ρ Σ_t ‖p^r_{t+1} − p^s_{t+1}(p^r_t, p^r_{t−1}, ρ)‖²`, a teacher-forced one-step
//! prediction from the recorded (or reconstructed) positions.
//!
//! - The forward model ([`teacher`]) is the implicit solver's frame, with its Jacobian by the
//!   implicit function theorem ([`crate::cloth::solver::sensitivity`]).
//! - [`optimise()`]: Levenberg–Marquardt in log space, clamped to HOOD's training ranges.
//! - What motion can determine: inertia, gravity and stretching scale with density, μ and λ,
//!   bending with k, while contact and friction do not scale with ρ. Away from contact
//!   `E(x; cρ) = c E(x; ρ)` and the minimiser does not move, so motion fixes the ratios μ/ρ_A,
//!   λ/ρ_A and k/ρ_A (ρ_A the area density) and the overall scale only weakly, through
//!   contact. The report gives the ratios, the eigen-analysis of `JᵀJ` in log space (its
//!   weakest direction is the scale) and [`landscape`] plots the valley. With the density known
//!   (`--density`, a user can weigh the fabric) the rest is determined.

pub mod config;
pub mod landscape;
pub mod optimise;
pub mod reconstruction;
pub mod teacher;

pub use config::{FitConfig, FitParameter, FitSettings, RestShape};
pub use landscape::Landscape;
pub use optimise::{IterationRecord, Optimum, optimise};
pub use reconstruction::{
    EdgeStrain, MotionScale, ReconstructedMotion, edge_strain, motion_scale, reconstructed_motion,
    smooth_motion,
};
pub use teacher::{OneStepData, Prediction, StepsEvaluation};

use crate::Result;
use crate::cloth::Material;
use crate::cloth::pins::PinRule;
use crate::cloth::solver::linalg::symmetric_eigen;
use crate::cloth::solver::{MATERIAL_PARAMETERS, SolverConfig, TangentReport};
use crate::train::plot::{Series, line_plot};
use indicatif::ProgressBar;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The three ratios motion determines, `[μ/ρ_A, λ/ρ_A, k/ρ_A]`.
pub fn ratios(m: &Material) -> [f64; 3] {
    let d = m.density as f64;
    [
        m.lame_mu as f64 / d,
        m.lame_lambda as f64 / d,
        m.bending as f64 / d,
    ]
}

/// Ratio names, in the order of [`ratios`].
pub const RATIO_NAMES: [&str; 3] = [
    "lame_mu_per_density",
    "lame_lambda_per_density",
    "bending_per_density",
];

/// How well the data pin down each direction of log ρ: the eigen-decomposition of `JᵀJ`
/// (all four parameters, at the optimum), eigenvalues ascending, relative to the largest.
#[derive(Debug, Clone, Serialize)]
pub struct Identifiability {
    pub relative_eigenvalues: [f64; 4],
    /// Unit eigenvectors in `[log density, log μ, log λ, log k]`, same order.
    pub directions: [[f64; 4]; 4],
    /// `|weakest · (1,1,1,1)/2|`: 1 when the weakest direction is the overall scale.
    pub weakest_is_scale: f64,
}

fn identifiability(jtj: &[[f64; 4]; 4]) -> Identifiability {
    let (values, vectors) = symmetric_eigen(jtj);
    let mut order = [0, 1, 2, 3];
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let top = values
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1e-300);
    let directions: [[f64; 4]; 4] = order.map(|k| std::array::from_fn(|i| vectors[i][k]));
    let w = directions[0];
    Identifiability {
        relative_eigenvalues: order.map(|k| values[k] / top),
        directions,
        weakest_is_scale: (w.iter().sum::<f64>() * 0.5).abs(),
    }
}

/// The fit compared with the material the sequence was made with (synthetic data).
#[derive(Debug, Clone, Serialize)]
pub struct ReferenceComparison {
    pub material: Material,
    /// `fitted / reference − 1` per parameter and ratio.
    pub relative_error: BTreeMap<String, f64>,
    /// RMS one-step error with the reference material, m: the floor the forward model reaches.
    pub rms_at_reference: f64,
}

/// `fit.json`.
#[derive(Debug, Clone, Serialize)]
pub struct FitReport {
    pub driver: &'static str,
    pub sequence: String,
    /// The fitted material: what `pica cloth simulate --material fit.json` reads.
    pub material: Material,
    /// `[density, μ, λ, k]`.
    pub rho: [f32; 4],
    pub fitted: Vec<FitParameter>,
    pub fixed: Vec<FitParameter>,
    pub start: Material,
    /// `μ/ρ_A`, `λ/ρ_A`, `k/ρ_A`: what motion determines.
    pub ratios: BTreeMap<String, f64>,
    /// Whether the overall scale is known: density given (not fitted).
    pub scale_from_density: bool,
    pub identifiability: Identifiability,
    /// RMS one-step vertex error at the start and at the optimum, m.
    pub rms_start: f64,
    pub rms: f64,
    pub history: Vec<IterationRecord>,
    pub stop: &'static str,
    pub reference: Option<ReferenceComparison>,
    pub steps: Vec<usize>,
    pub vertices: usize,
    pub free_vertices: usize,
    pub body: bool,
    pub unconverged_steps: usize,
    pub tangents: TangentReport,
    pub solver: SolverConfig,
    /// Where the solver settings came from.
    pub solver_source: String,
    pub landscape: Option<Landscape>,
    pub seconds: f64,
    /// `--run`: what the reconstructed motion asks of the simulator (set by the caller).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reconstruction: Option<ReconstructionReport>,
}

/// The reconstructed motion's pins and strain (`pica cloth fit --run`).
#[derive(Debug, Clone, Serialize)]
pub struct ReconstructionReport {
    pub pinned: usize,
    pub pin_rule: PinRule,
    /// The rest shape of the forward model.
    pub rest: RestShape,
    /// σ of the temporal smoothing applied (frames; 0 = none).
    pub smooth: f64,
    /// The reconstruction's edge strain against that rest shape.
    pub strain: EdgeStrain,
    /// The reconstruction's motion per frame, and the ground-truth garment's over the same
    /// frames when the capture has one (`ground_truth/cloth.npz`).
    pub motion: MotionScale,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ground_truth_motion: Option<MotionScale>,
}

/// Runs the whole fit: optimise, compare with the sequence's own material when it has one,
/// the landscape when configured. `bar` gets the LM iterations then the landscape points.
pub fn fit_material(
    data: &OneStepData,
    config: &FitConfig,
    reference: Option<&Material>,
    sequence: &str,
    solver_source: &str,
    bar: &ProgressBar,
) -> Result<FitReport> {
    let clock = std::time::Instant::now();
    let settings = &config.fit;
    bar.set_length(settings.iterations as u64);
    let optimum = optimise(data, &config.start, settings, bar)?;
    let m = optimum.material;
    let reference = reference
        .map(|r| -> Result<ReferenceComparison> {
            let mut relative_error = BTreeMap::new();
            for (j, name) in MATERIAL_PARAMETERS.iter().enumerate() {
                relative_error.insert(
                    name.to_string(),
                    (m.to_array()[j] / r.to_array()[j]) as f64 - 1.0,
                );
            }
            for ((name, f), t) in RATIO_NAMES.iter().zip(ratios(&m)).zip(ratios(r)) {
                relative_error.insert(name.to_string(), f / t - 1.0);
            }
            Ok(ReferenceComparison {
                material: *r,
                relative_error,
                rms_at_reference: data.evaluate(r, None, false)?.rms(),
            })
        })
        .transpose()?;
    let landscape = if settings.landscape_size >= 2 {
        let steps = teacher::spread(data.steps(), settings.landscape_frames);
        let n = settings.landscape_size;
        bar.set_length((settings.iterations + n * n) as u64);
        bar.set_position(settings.iterations as u64);
        bar.set_message("landscape");
        Some(landscape::landscape(
            data,
            &m,
            n,
            settings.landscape_decades,
            &steps,
            bar,
        )?)
    } else {
        None
    };
    Ok(FitReport {
        driver: "solver",
        sequence: sequence.to_string(),
        material: m,
        rho: m.to_array(),
        fitted: settings.parameters.clone(),
        fixed: optimise::fixed_parameters(settings),
        start: config.start,
        ratios: RATIO_NAMES
            .iter()
            .zip(ratios(&m))
            .map(|(n, v)| (n.to_string(), v))
            .collect(),
        scale_from_density: !settings.parameters.contains(&FitParameter::Density),
        identifiability: identifiability(&optimum.end.jtj),
        rms_start: optimum.start.rms(),
        rms: optimum.end.rms(),
        history: optimum.history,
        stop: optimum.stop,
        reference,
        steps: data.steps().to_vec(),
        vertices: data.vertex_count(),
        free_vertices: data.free_vertex_count(),
        body: data.has_body(),
        unconverged_steps: optimum.end.unconverged,
        tangents: optimum.end.tangents,
        solver: data.solver().clone(),
        solver_source: solver_source.to_string(),
        landscape,
        seconds: clock.elapsed().as_secs_f64(),
        reconstruction: None,
    })
}

fn write_image(path: &Path, img: &image::RgbImage) -> Result<()> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| crate::Error::invalid(path.display().to_string(), e.to_string()))?;
    crate::io::write_atomic(path, &bytes)
}

impl FitReport {
    /// Writes `fit.json`, `loss.png` (RMS over iterations, log scale) and, with a landscape,
    /// `landscape.png` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| crate::Error::io(dir, e))?;
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| crate::Error::invalid("fit.json", e.to_string()))?;
        crate::io::write_atomic(&dir.join("fit.json"), text.as_bytes())?;
        let mut points = vec![(0.0, self.rms_start)];
        points.extend(self.history.iter().map(|h| (h.iteration as f64, h.rms)));
        let plot = line_plot(
            &[Series {
                points: &points,
                color: [30, 90, 200],
            }],
            480,
            320,
            true,
        );
        write_image(&dir.join("loss.png"), &plot)?;
        if let Some(l) = &self.landscape {
            let img = l.image(
                32,
                &self.material,
                self.reference.as_ref().map(|r| &r.material),
            );
            write_image(&dir.join("landscape.png"), &img)?;
        }
        Ok(())
    }

    /// A few lines for the terminal.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "fitted {} in {} iterations ({}): one-step RMS {:.4} mm → {:.4} mm\n",
            self.fitted
                .iter()
                .map(|p| p.name())
                .collect::<Vec<_>>()
                .join(", "),
            self.history.len(),
            self.stop,
            self.rms_start * 1e3,
            self.rms * 1e3
        );
        let r = self.rho;
        s += &format!(
            "ρ = density {:.5} kg/m², μ {:.1} Pa, λ {:.1} Pa, k {:.4e} N·m\n",
            r[0], r[1], r[2], r[3]
        );
        for (n, v) in &self.ratios {
            s += &format!("  {n} = {v:.5e}\n");
        }
        if !self.scale_from_density {
            s += &format!(
                "  the overall scale is weakly determined (density fitted): weakest direction of JᵀJ is {:.0}% the scale, relative eigenvalue {:.1e}\n",
                self.identifiability.weakest_is_scale * 100.0,
                self.identifiability.relative_eigenvalues[0]
            );
        }
        if self.unconverged_steps > 0 || self.tangents.max_relative_residual > 1e-3 {
            s += &format!(
                "  warning: the solver did not converge on {} of the {} steps (tangent CG residual {:.1e}): the forward model does not explain this motion, so the fitted ρ is not reliable\n",
                self.unconverged_steps,
                self.steps.len(),
                self.tangents.max_relative_residual
            );
        }
        if let Some(rc) = &self.reconstruction {
            s += &format!(
                "  reconstruction: {} pinned ({:?}); edge strain against the {:?} rest shape: mean {:+.2}%, |ε| mean {:.2}% p95 {:.2}% max {:.1}%\n",
                rc.pinned,
                rc.pin_rule,
                rc.rest,
                rc.strain.mean * 100.0,
                rc.strain.mean_abs * 100.0,
                rc.strain.p95_abs * 100.0,
                rc.strain.max_abs * 100.0
            );
            s += &format!(
                "  reconstruction motion per frame: step RMS {:.1} mm, second difference RMS {:.1} mm",
                rc.motion.step_rms * 1e3,
                rc.motion.second_difference_rms * 1e3
            );
            if let Some(gt) = &rc.ground_truth_motion {
                s += &format!(
                    " (ground-truth garment: {:.1} mm, {:.1} mm)",
                    gt.step_rms * 1e3,
                    gt.second_difference_rms * 1e3
                );
            }
            s += "\n";
        }
        if let Some(rf) = &self.reference {
            s += "  against the sequence's own material:";
            for (n, e) in &rf.relative_error {
                s += &format!(" {n} {:+.2}%", e * 100.0);
            }
            s += &format!("; RMS there {:.4} mm\n", rf.rms_at_reference * 1e3);
        }
        s
    }
}
