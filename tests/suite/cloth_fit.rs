//! Fitting the garment material (issue #14, solver driver): the implicit-function-theorem
//! tangents against finite differences of the solver's step, the scale invariance of the
//! minimiser without contact, exact recovery on sequences simulated at one substep, and the
//! `pica cloth fit` command with its bad inputs.

use glam::DVec3;
use pica::cloth::Material;
use pica::cloth::eval::{BodySequence, EvalSequence};
use pica::cloth::fit::{FitConfig, FitParameter, OneStepData, fit_material};
use pica::cloth::scene::{Scene, SkirtResolution, pinned_square, skirt_on_capsule};
use pica::cloth::solver::{BodyStep, ClothModel, ClothSimulator, SolverConfig};
use std::process::Command;

/// Neither HOOD's default nor a round multiple of it.
fn heavy_stiff() -> Material {
    Material {
        density: 0.35,
        lame_mu: 41_000.0,
        lame_lambda: 21_000.0,
        bending: 2.4e-4,
    }
}

fn tight_solver(substeps: usize) -> SolverConfig {
    SolverConfig {
        substeps,
        max_substeps: substeps,
        tolerance: 1e-7,
        cg_tolerance: 1e-10,
        max_newton_iterations: 200,
        ..SolverConfig::default()
    }
}

/// Simulates `scene` for `frames` frames with `material`, recording a sequence.
fn simulate(
    scene: &Scene,
    material: &Material,
    solver: &SolverConfig,
    frames: usize,
) -> EvalSequence {
    let model = ClothModel::new(scene.rest.clone(), scene.faces.clone(), material, false).unwrap();
    let mut sim = ClothSimulator::new(model, solver.clone(), scene.pinned.clone()).unwrap();
    let mut cloth = vec![sim.positions().to_vec()];
    for f in 0..frames {
        let body = scene.body.as_ref().map(|b| BodyStep {
            faces: &b.faces,
            start: &b.frames[f],
            end: &b.frames[f + 1],
        });
        let pins = scene.pin_trajectory.as_ref().map(|p| p[f + 1].as_slice());
        let r = sim.step(body, pins).unwrap();
        assert!(r.converged, "frame {f} did not converge: {r:?}");
        cloth.push(sim.positions().to_vec());
    }
    EvalSequence {
        rest: scene.rest.clone(),
        cloth_faces: scene.faces.iter().map(|f| f.map(|v| v as u32)).collect(),
        cloth,
        body: scene.body.as_ref().map(|b| BodySequence {
            frames: b.frames[..=frames].to_vec(),
            faces: b.faces.iter().map(|f| f.map(|v| v as u32)).collect(),
        }),
        material: Some(*material),
        pinned: scene.pinned.iter().map(|&v| v as u32).collect(),
    }
}

fn skirt() -> Scene {
    skirt_on_capsule(
        40,
        30.0,
        SkirtResolution {
            around: 20,
            rings: 8,
        },
    )
}

fn scaled(m: &Material, log: [f64; 4]) -> Material {
    let a = m.to_array();
    Material::from_array(std::array::from_fn(|j| (a[j] as f64 * log[j].exp()) as f32)).unwrap()
}

/// `∂x/∂ log ρ_j` from the IFT against central differences of the converged step.
fn check_tangents(seq: &EvalSequence, solver: SolverConfig, t: usize, what: &str) {
    let settings = FitConfig::default().fit;
    let data = OneStepData::new(seq, solver, &settings).unwrap();
    let m = seq.material.unwrap();
    let p = data.predict(&m, t, true).unwrap();
    assert!(p.converged);
    assert_eq!(
        p.tangent_report.indefinite_substeps, 0,
        "{what}: exact Hessian indefinite"
    );
    let tangents = p.tangents.unwrap();
    // A step of 1% in ρ_j: central differences are then accurate to ~1e-4 relative, far above
    // the solver's own error (a gradient norm of 1e-7 N leaves x* within ~1e-8 m).
    let h = 1e-2;
    for j in 0..4 {
        let mut up = [0.0; 4];
        up[j] = h;
        let mut down = [0.0; 4];
        down[j] = -h;
        let xp = data.predict(&scaled(&m, up), t, false).unwrap().positions;
        let xm = data.predict(&scaled(&m, down), t, false).unwrap().positions;
        let fd: Vec<DVec3> = xp
            .iter()
            .zip(&xm)
            .map(|(p, q)| (*p - *q) / (2.0 * h))
            .collect();
        let scale = fd.iter().map(|v| v.length()).fold(0.0, f64::max);
        let worst = tangents[j]
            .iter()
            .zip(&fd)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f64::max);
        assert!(
            scale > 1e-9,
            "{what}: parameter {j} moves nothing (scale {scale:e}); the check would be empty"
        );
        assert!(
            worst <= 5e-3 * scale,
            "{what}: parameter {j}: IFT tangent off by {worst:e} (largest FD entry {scale:e})"
        );
    }
}

#[test]
fn ift_tangents_match_finite_differences_with_contact_and_through_substeps() {
    // One substep against a moving body (contact, friction): the IFT is exact there.
    let scene = skirt();
    let seq = simulate(&scene, &heavy_stiff(), &tight_solver(1), 10);
    check_tangents(&seq, tight_solver(1), 8, "skirt, 1 substep");
    // Two substeps without a body: the tangent is carried through the inner step.
    let square = pinned_square(8, 0.5, 1.0);
    let seq = simulate(&square, &heavy_stiff(), &tight_solver(2), 6);
    check_tangents(&seq, tight_solver(2), 4, "square, 2 substeps");
}

#[test]
fn without_contact_the_minimiser_ignores_the_overall_scale_of_the_material() {
    let square = pinned_square(8, 0.5, 1.0);
    let seq = simulate(&square, &heavy_stiff(), &tight_solver(1), 6);
    let data = OneStepData::new(&seq, tight_solver(1), &FitConfig::default().fit).unwrap();
    let m = heavy_stiff();
    let p1 = data.predict(&m, 4, true).unwrap();
    let (x1, tangents) = (p1.positions, p1.tangents);
    let x2 = data
        .predict(&scaled(&m, [2f64.ln(); 4]), 4, false)
        .unwrap()
        .positions;
    let moved = x1
        .iter()
        .zip(&seq.cloth[4])
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f64::max);
    let diff = x1
        .iter()
        .zip(&x2)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f64::max);
    assert!(moved > 1e-3, "the step moves the cloth ({moved:e} m)");
    assert!(diff < 1e-8, "x*(ρ) and x*(2ρ) differ by {diff:e} m");
    // The same statement infinitesimally: the four tangents sum to zero.
    let t = tangents.unwrap();
    let sum = (0..x1.len())
        .map(|i| (t[0][i] + t[1][i] + t[2][i] + t[3][i]).length())
        .fold(0.0, f64::max);
    let largest = t.iter().flatten().map(|v| v.length()).fold(0.0, f64::max);
    assert!(
        sum < 1e-6 * largest,
        "Σ_j ∂x/∂log ρ_j = {sum:e} (largest {largest:e})"
    );
    // A single parameter does move it.
    let x3 = data
        .predict(&scaled(&m, [0.0, 0.0, 0.0, 2f64.ln()]), 4, false)
        .unwrap()
        .positions;
    let d3 = x1
        .iter()
        .zip(&x3)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f64::max);
    assert!(d3 > 1e-6, "doubling k alone moves the minimiser ({d3:e} m)");
}

#[test]
fn the_fit_recovers_the_material_of_a_one_substep_sequence() {
    let truth = heavy_stiff();
    let solver = SolverConfig {
        substeps: 1,
        max_substeps: 1,
        tolerance: 1e-7,
        max_newton_iterations: 200,
        ..SolverConfig::default()
    };
    let seq = simulate(&skirt(), &truth, &solver, 40);
    let mut config = FitConfig {
        solver: solver.clone(),
        ..FitConfig::default()
    };
    config.fit.max_frames = 24;
    config.fit.landscape_size = 0;
    // Density known: μ, λ and k are determined.
    config.start.density = truth.density;
    config.fit.parameters = vec![
        FitParameter::LameMu,
        FitParameter::LameLambda,
        FitParameter::Bending,
    ];
    let data = OneStepData::new(&seq, solver.clone(), &config.fit).unwrap();
    let bar = indicatif::ProgressBar::hidden();
    let report = fit_material(&data, &config, Some(&truth), "skirt", "test", &bar).unwrap();
    let err = &report.reference.as_ref().unwrap().relative_error;
    assert!(
        report.rms < 0.05 * report.rms_start,
        "rms {} from {}",
        report.rms,
        report.rms_start
    );
    for name in ["lame_mu", "bending"] {
        assert!(
            err[name].abs() < 0.01,
            "{name}: {:+.3}% ({})",
            err[name] * 100.0,
            report.summary()
        );
    }
    assert!(err["density"] == 0.0, "density was given");
    // Density fitted too: the ratios are what the motion fixes.
    let mut all = config.clone();
    all.start = Material::default();
    all.fit.parameters = FitParameter::ALL.to_vec();
    let report = fit_material(&data, &all, Some(&truth), "skirt", "test", &bar).unwrap();
    let err = &report.reference.as_ref().unwrap().relative_error;
    for name in ["lame_mu_per_density", "bending_per_density"] {
        assert!(
            err[name].abs() < 0.02,
            "{name}: {:+.3}% ({})",
            err[name] * 100.0,
            report.summary()
        );
    }
    assert!(!report.scale_from_density);
    assert!(
        !report.summary().contains("warning"),
        "a converged fit carries no warning"
    );
    // A forward model that cannot converge is reported, not silently fitted.
    let crippled = SolverConfig {
        max_newton_iterations: 1,
        ..solver
    };
    let mut quick = config.clone();
    quick.fit.iterations = 0;
    let data = OneStepData::new(&seq, crippled, &quick.fit).unwrap();
    let report = fit_material(&data, &quick, Some(&truth), "skirt", "test", &bar).unwrap();
    assert!(report.unconverged_steps > 0);
    assert!(
        report
            .summary()
            .contains("warning: the solver did not converge"),
        "{}",
        report.summary()
    );
}

fn pica(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(args)
        .output()
        .expect("pica runs")
}

/// Runs `pica cloth fit ARGS --out OUT`, requires success and returns its fit.json.
fn fit_report(args: &[&str], out: &std::path::Path) -> serde_json::Value {
    let mut full = vec!["cloth", "fit"];
    full.extend_from_slice(args);
    let out_s = out.display().to_string();
    full.extend(["--out", out_s.as_str()]);
    let run = pica(&full);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    serde_json::from_slice(&std::fs::read(out.join("fit.json")).unwrap()).unwrap()
}

#[test]
fn cli_fits_a_simulated_sequence_and_its_result_drives_the_simulator() {
    let dir = std::env::temp_dir().join(format!("pica-fit-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let sim = dir.join("sim");
    let s = |p: &std::path::Path| p.display().to_string();
    let out = pica(&[
        "cloth",
        "simulate",
        "--scene",
        "skirt",
        "--frames",
        "14",
        "--material",
        "0.3,30000,30000,1e-4",
        "--out",
        &s(&sim),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let seq = sim.join("sequence.npz");
    let fit = dir.join("fit");
    let report = fit_report(
        &[
            "--sequence",
            &s(&seq),
            "--density",
            "0.3",
            "--set",
            "fit.max_frames=6",
            "--set",
            "fit.iterations=8",
            "--set",
            "fit.landscape_size=3",
            "--set",
            "fit.landscape_frames=2",
        ],
        &fit,
    );
    assert_eq!(
        report["fitted"],
        serde_json::json!(["lame_mu", "lame_lambda", "bending"])
    );
    assert!(report["rms"].as_f64().unwrap() < report["rms_start"].as_f64().unwrap());
    assert_eq!(report["landscape"]["rms"].as_array().unwrap().len(), 3);
    assert!(fit.join("loss.png").is_file() && fit.join("landscape.png").is_file());
    let bend = report["reference"]["relative_error"]["bending"]
        .as_f64()
        .unwrap();
    assert!(bend.abs() < 0.25, "bending off by {:+.1}%", bend * 100.0);
    // The result drives the simulator.
    let again = dir.join("again");
    let out = pica(&[
        "cloth",
        "simulate",
        "--scene",
        "skirt",
        "--frames",
        "2",
        "--material",
        &s(&fit.join("fit.json")),
        "--out",
        &s(&again),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let resolved = std::fs::read_to_string(again.join("config.resolved.toml")).unwrap();
    let density = format!("density = {}", report["material"]["density"]);
    assert!(resolved.contains(&density), "{density} not in\n{resolved}");
    // Bad inputs: one line naming what is wrong, nothing written.
    for (args, expect) in [
        (
            vec!["--fit", "density,stiffness"],
            "\"stiffness\" is not one of",
        ),
        (
            vec!["--density", "5"],
            "density = 5: expected a value in HOOD's training range",
        ),
        (vec!["--set", "fit.first_frame=14"], "leave no step"),
        (vec!["--set", "fit.parameters=[]"], "fit.parameters"),
    ] {
        let bad = dir.join("bad");
        let mut full = vec!["cloth", "fit", "--sequence"];
        let seq_s = s(&seq);
        let bad_s = s(&bad);
        full.push(&seq_s);
        full.extend(["--out", &bad_s]);
        full.extend(args.iter().copied());
        let out = pica(&full);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(expect), "{args:?}: {err}");
        assert!(!bad.exists(), "{args:?} left {}", bad.display());
    }
    let out = pica(&[
        "cloth",
        "simulate",
        "--scene",
        "skirt",
        "--frames",
        "2",
        "--material",
        &s(&sim.join("report.json")),
        "--out",
        &s(&dir.join("bad2")),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("expected a \"material\" object"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_teacher_velocity_is_the_last_substep_of_a_quadratic_path() {
    use pica::cloth::fit::teacher::teacher_velocity;
    // x(s) = p + v s + a s²/2 (s in frames); the last substep of n ends at s = 0.
    let (p, v, a) = (
        DVec3::new(0.1, 1.0, -0.3),
        DVec3::new(0.02, -0.01, 0.005),
        DVec3::new(0.0, -0.011, 0.003),
    );
    let x = |s: f64| p + v * s + a * (0.5 * s * s);
    for n in [1usize, 2, 3, 4] {
        let h = 1.0 / n as f64;
        let got = teacher_velocity(Some(&[x(-2.0)]), &[x(-1.0)], &[x(0.0)], n)[0];
        let want = (x(0.0) - x(-h)) * n as f64;
        assert!(
            (got - want).length() < 1e-15,
            "n = {n}: {got:?} vs {want:?}"
        );
        if n > 1 {
            // The plain difference lags: it is off by about a/2·(1 − 1/n).
            let plain = x(0.0) - x(-1.0);
            assert!((plain - want).length() > 1e-3 * a.length());
        }
    }
}

#[test]
fn the_shipped_fit_config_is_the_built_in_default_written_out() {
    let path = crate::common::root().join("configs/fit.toml");
    let shipped: FitConfig = pica::config::load_config(&path, &[]).unwrap();
    assert_eq!(shipped, FitConfig::default());
    // Every key is written out: the file's tables have as many keys as the serialised default.
    let text = std::fs::read_to_string(&path).unwrap();
    let file: toml::Table = text.parse().unwrap();
    let default: toml::Table = toml::to_string(&FitConfig::default())
        .unwrap()
        .parse()
        .unwrap();
    for (table, keys) in &default {
        let got = file[table].as_table().unwrap();
        for key in keys.as_table().unwrap().keys() {
            assert!(
                got.contains_key(key),
                "configs/fit.toml lacks [{table}] {key}"
            );
        }
    }
}

#[test]
fn cli_fits_the_reconstructed_clothing_of_a_trained_run() {
    let dir = std::env::temp_dir().join(format!("pica-fit-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let capture = dir.join("capture");
    crate::common::generate_tiny_capture(&capture);
    let train = |name: &str, extra: &[&str]| {
        let run = dir.join(name);
        crate::common::train_tiny_run(&capture, &run, extra);
        run
    };
    let run = train("run", &[]);
    let s = |p: &std::path::Path| p.display().to_string();
    let fit = dir.join("fit");
    let report = fit_report(
        &[
            "--run",
            &s(&run),
            "--set",
            "fit.max_frames=3",
            "--set",
            "fit.iterations=2",
            "--set",
            "fit.landscape_size=0",
            "--set",
            "start.bending=0.0002",
        ],
        &fit,
    );
    assert!(
        report["sequence"]
            .as_str()
            .unwrap()
            .contains("reconstructed clothing")
    );
    assert!(report["steps"].as_array().is_some_and(|s| !s.is_empty()));
    assert!(report["body"].as_bool().unwrap());
    // One key of [start] changed alone: the others keep HOOD's defaults.
    assert_eq!(report["start"]["bending"].as_f64().unwrap() as f32, 2e-4);
    assert_eq!(
        report["start"]["density"].as_f64().unwrap() as f32,
        Material::default().density
    );
    // The tiny capture's true material is the comparison, its synth.json the solver settings.
    assert!(report["reference"]["relative_error"]["bending"].is_number());
    assert!(
        report["solver_source"]
            .as_str()
            .unwrap()
            .ends_with("synth.json")
    );
    assert!(
        report["free_vertices"].as_u64() < report["vertices"].as_u64(),
        "a pinned waistband"
    );
    // The reconstruction's pins and strain: the pinned count is the fit's own, the strain a
    // measurement (finite, ordered mean ≤ p95 ≤ max).
    let rc = &report["reconstruction"];
    assert_eq!(
        rc["pinned"].as_u64().unwrap(),
        report["vertices"].as_u64().unwrap() - report["free_vertices"].as_u64().unwrap()
    );
    assert!(rc["pin_rule"].is_string(), "{rc}");
    let st = |k: &str| rc["strain"][k].as_f64().unwrap();
    assert!(st("mean_abs").is_finite() && st("mean_abs") <= st("p95_abs") + 1e-12);
    assert!(
        st("p95_abs") <= st("max_abs") && st("samples") > 0.0,
        "{rc}"
    );
    assert_eq!(rc["rest"], "canonical");
    assert_eq!(rc["pin_rule"], "height-band");
    use pica::cloth::fit::{RestShape, reconstructed_motion};
    use pica::cloth::pins::PinRule;
    let loaded = pica::train::run::load_run(&run, None).unwrap();
    let motion =
        |rule, rest, first| reconstructed_motion(&loaded, 0.01, rule, rest, first, None, 0.0);
    // The first-frame rest shape: the sequence's rest is that frame, exactly; the frames are the
    // canonical-rest sequence's.
    let first = motion(PinRule::HeightBand, RestShape::FirstFrame, 2).unwrap();
    assert_eq!(first.sequence.rest, first.sequence.cloth[1]);
    let canonical = motion(PinRule::HeightBand, RestShape::Canonical, 2).unwrap();
    assert_ne!(canonical.sequence.rest, first.sequence.rest);
    assert_eq!(canonical.sequence.cloth, first.sequence.cloth);
    // The top-loop rule pins the cut's top boundary loop: at least as many vertices as the
    // height band on a mask cut's jagged top, and the rule is recorded.
    let loop_pins = motion(PinRule::TopLoop, RestShape::Canonical, 2).unwrap();
    assert_eq!(loop_pins.pin_rule, PinRule::TopLoop);
    assert!(loop_pins.sequence.pinned.len() >= canonical.sequence.pinned.len());
    let report = fit_report(
        &[
            "--run",
            &s(&run),
            "--set",
            "fit.max_frames=2",
            "--set",
            "fit.iterations=1",
            "--set",
            "fit.landscape_size=0",
            "--set",
            "fit.rest=\"first-frame\"",
            "--set",
            "fit.pin_rule=\"top-loop\"",
        ],
        &dir.join("fit-first"),
    );
    assert_eq!(report["reconstruction"]["rest"], "first-frame");
    assert_eq!(report["reconstruction"]["pin_rule"], "top-loop");
    // A first frame past the sequence is named.
    let err = motion(PinRule::HeightBand, RestShape::FirstFrame, 10_000)
        .unwrap_err()
        .to_string();
    assert!(err.contains("fit.first_frame"), "{err}");
    // A run without a clothing layer has no garment to fit.
    let single = train("single", &["data.clothing=\"none\""]);
    let out = pica(&[
        "cloth",
        "fit",
        "--run",
        &s(&single),
        "--out",
        &s(&dir.join("bad")),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("no clothing layer"), "{err}");
    assert!(!dir.join("bad").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn edge_strain_measures_stretch_against_the_rest_mesh() {
    use pica::cloth::fit::edge_strain;
    let scene = pinned_square(4, 0.5, 1.0);
    let rest = scene.rest.clone();
    let rotate = glam::DQuat::from_rotation_y(0.7);
    let seq = |frames: Vec<Vec<DVec3>>| EvalSequence {
        rest: rest.clone(),
        cloth_faces: scene.faces.iter().map(|f| f.map(|v| v as u32)).collect(),
        cloth: frames,
        body: None,
        material: None,
        pinned: Vec::new(),
    };
    // A rigid motion strains nothing.
    let moved: Vec<DVec3> = rest.iter().map(|p| rotate * *p + DVec3::Y).collect();
    let s = edge_strain(&seq(vec![rest.clone(), moved])).unwrap();
    assert!(s.max_abs < 1e-12 && s.mean.abs() < 1e-12, "{s:?}");
    // A frame at rest and one scaled by 1.1: every edge 0 then +10 %.
    let grown: Vec<DVec3> = rest.iter().map(|p| *p * 1.1).collect();
    let s = edge_strain(&seq(vec![rest.clone(), grown])).unwrap();
    assert!((s.mean - 0.05).abs() < 1e-12 && (s.mean_abs - 0.05).abs() < 1e-12);
    assert!((s.max_abs - 0.1).abs() < 1e-12 && (s.p95_abs - 0.1).abs() < 1e-12);
    // Compression counts in |ε| and lowers the signed mean.
    let shrunk: Vec<DVec3> = rest.iter().map(|p| *p * 0.9).collect();
    let s = edge_strain(&seq(vec![shrunk])).unwrap();
    assert!((s.mean + 0.1).abs() < 1e-12 && (s.mean_abs - 0.1).abs() < 1e-12);
    // A frame with the wrong vertex count is named.
    let err = edge_strain(&seq(vec![rest.clone(), rest[1..].to_vec()]))
        .unwrap_err()
        .to_string();
    assert!(err.contains("frame 1"), "{err}");
}

/// The reconstruction's motion scale: a constant velocity has no second difference; a
/// ±a jitter about a fixed point has steps of 2a and second differences of 4a; a gap in the
/// frame numbers breaks the pairs and triples that span it.
#[test]
fn motion_scale_separates_steady_motion_from_jitter() {
    use pica::cloth::fit::motion_scale;
    let points = [DVec3::ZERO, DVec3::X, DVec3::new(0.0, 2.0, 1.0)];
    let v = DVec3::new(0.003, -0.004, 0.0); // 5 mm per frame
    let steady: Vec<Vec<DVec3>> = (0..6)
        .map(|t| points.iter().map(|p| *p + v * t as f64).collect())
        .collect();
    let m = motion_scale(&steady, None).unwrap();
    assert!(
        (m.step_rms - 0.005).abs() < 1e-12 && m.second_difference_rms < 1e-12,
        "{m:?}"
    );
    assert_eq!((m.steps, m.triples), (5, 4));
    let a = 0.002;
    let jitter: Vec<Vec<DVec3>> = (0..6)
        .map(|t| {
            let s = if t % 2 == 0 { a } else { -a };
            points.iter().map(|p| *p + DVec3::Z * s).collect()
        })
        .collect();
    let m = motion_scale(&jitter, None).unwrap();
    assert!((m.step_rms - 2.0 * a).abs() < 1e-12, "{m:?}");
    assert!((m.second_difference_rms - 4.0 * a).abs() < 1e-12, "{m:?}");
    // Frames 0 1 2 | 10 11 12: two pairs and one triple on each side of the gap.
    let m = motion_scale(&jitter, Some(&[0, 1, 2, 10, 11, 12])).unwrap();
    assert_eq!((m.steps, m.triples), (4, 2));
    // Errors: one frame, mismatched numbers, a frame of another size.
    assert!(motion_scale(&steady[..1], None).is_err());
    assert!(motion_scale(&steady, Some(&[0, 1])).is_err());
    let mut bad = steady.clone();
    bad[3].pop();
    let e = motion_scale(&bad, None).unwrap_err().to_string();
    assert!(e.contains("frame 3"), "{e}");
}

/// Temporal smoothing: a linear motion is kept (the Gaussian is symmetric and renormalised,
/// so only the runs' ends move, towards their inside), an alternating jitter shrinks by the
/// kernel's alternating sum, and a gap in the frame numbers keeps the runs apart.
#[test]
fn smooth_motion_removes_jitter_and_keeps_steady_motion() {
    use pica::cloth::fit::{motion_scale, smooth_motion};
    let v = DVec3::new(0.003, 0.0, 0.001);
    let steady: Vec<Vec<DVec3>> = (0..12).map(|t| vec![v * t as f64, DVec3::X]).collect();
    let numbers: Vec<u32> = (0..12).collect();
    let mut s = steady.clone();
    smooth_motion(&mut s, &numbers, 1.0).unwrap();
    for t in 3..9 {
        assert!((s[t][0] - steady[t][0]).length() < 1e-12, "frame {t}");
    }
    assert!((s[0][1] - DVec3::X).length() < 1e-12);
    let jitter: Vec<Vec<DVec3>> = (0..12)
        .map(|t| vec![DVec3::Z * if t % 2 == 0 { 0.002 } else { -0.002 }])
        .collect();
    let before = motion_scale(&jitter, None).unwrap().second_difference_rms;
    let mut s = jitter.clone();
    smooth_motion(&mut s, &numbers, 1.0).unwrap();
    // Interior frames: the jitter times Σ_d (−1)^d w_d / Σ_d w_d for the σ = 1 kernel.
    let w: Vec<f64> = (-3i32..=3)
        .map(|d| (-0.5 * f64::from(d * d)).exp())
        .collect();
    let alt = (-3i32..=3)
        .zip(&w)
        .map(|(d, w)| if d % 2 == 0 { *w } else { -*w })
        .sum::<f64>()
        / w.iter().sum::<f64>();
    assert!(
        (s[6][0].z - 0.002 * alt).abs() < 1e-12,
        "{} vs {}",
        s[6][0].z,
        0.002 * alt
    );
    assert!(motion_scale(&s, None).unwrap().second_difference_rms < 0.2 * before);
    // Two runs: 0..6 and 20..26. The first run's last frame sees nothing of the second.
    let gap: Vec<u32> = (0..6).chain(20..26).collect();
    let mut two: Vec<Vec<DVec3>> = (0..12)
        .map(|t| vec![DVec3::X * if t < 6 { 0.0 } else { 1.0 }])
        .collect();
    smooth_motion(&mut two, &gap, 2.0).unwrap();
    assert!(two[5][0].length() < 1e-12 && (two[6][0].x - 1.0).abs() < 1e-12);
    assert!(smooth_motion(&mut two, &gap, -1.0).is_err());
    assert!(smooth_motion(&mut two, &gap[1..], 1.0).is_err());
}

#[test]
fn solver_overrides_apply_on_top_of_settings_from_elsewhere() {
    use pica::cloth::solver::SolverTable;
    let from_capture = SolverConfig {
        substeps: 2,
        friction: 0.3,
        ..SolverConfig::default()
    };
    let source = std::path::Path::new("synth.json");
    let o = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    // Only solver.* entries apply; everything else is the given table's.
    let got = SolverTable::overridden(
        from_capture.clone(),
        &o(&[
            "fit.iterations=3",
            "solver.substeps=4",
            "solver.max_substeps=16",
        ]),
        source,
    )
    .unwrap();
    assert_eq!(
        got,
        SolverConfig {
            substeps: 4,
            max_substeps: 16,
            ..from_capture.clone()
        }
    );
    assert_eq!(
        SolverTable::overridden(from_capture.clone(), &o(&["fit.iterations=3"]), source).unwrap(),
        from_capture
    );
    let bad_key = SolverTable::overridden(from_capture.clone(), &o(&["solver.nosuch=1"]), source)
        .unwrap_err()
        .to_string();
    assert!(bad_key.contains("nosuch"), "{bad_key}");
    let bad_value = SolverTable::overridden(from_capture, &o(&["solver.substeps=0"]), source)
        .unwrap_err()
        .to_string();
    assert!(bad_value.contains("substeps"), "{bad_value}");
}
