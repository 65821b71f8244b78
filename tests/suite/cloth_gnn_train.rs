//! Self-supervised training of the cloth GNN: the loss is the implicit solver's potential, one
//! iteration lowers it, a resumed run is bit-identical to an uninterrupted one, a tiny model
//! trained on a pinned square beats its untrained self, and the training set from the CC0 body
//! is what it claims. Tiny sizes (CPU, ndarray).

#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use glam::{DVec3, Vec3};
use pica::cloth::MATERIAL_RANGES;
use pica::cloth::Material;
use pica::cloth::driver::ClothDriver;
use pica::cloth::gnn::hood::to_hood_state_dict;
use pica::cloth::gnn::train::config::sample_material;
use pica::cloth::gnn::train::{GnnTrainConfig, GnnTrainer, Sample, TrainingSet};
use pica::cloth::gnn::{ClothGnn, GnnConfig, GnnDriver};
use pica::cloth::scene::{Scene, pinned_square};
use pica::cloth::solver::ClothModel;
use pica::cloth::solver::contact::Penalty;
use pica::cloth::solver::potential::StepProblem;
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pica-gnn-train-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn square() -> Scene {
    pinned_square(6, 0.4, 1.0)
}

/// A small, fast config on the pinned square: width 8, the HOOD schedule, fixed material.
fn tiny_config() -> GnnTrainConfig {
    let mut c = GnnTrainConfig {
        model: GnnConfig {
            latent_size: 8,
            seed: 3,
            ..GnnConfig::hood_postcvpr()
        },
        ..GnnTrainConfig::default()
    };
    c.train.warmup_iterations = 3;
    c.train.learning_rate = 1e-3;
    c.train.checkpoint_every = 1000;
    c.train.log_every = 1;
    c.data.material = Some(Material::default());
    c
}

fn trainer(config: GnnTrainConfig, run: &std::path::Path, resume: bool) -> GnnTrainer {
    let set = TrainingSet::from_scene(&square(), config.model.coarse_levels).unwrap();
    GnnTrainer::with_set(config, set, run, resume).unwrap()
}

#[test]
fn loss_is_the_implicit_solvers_potential_at_the_prediction() {
    let run = tmp("potential");
    let mut t = trainer(tiny_config(), &run, false);
    for _ in 0..3 {
        t.iterate().unwrap(); // the normaliser warm-up
    }
    let scene = square();
    for it in [3, 4] {
        for rec in t.evaluate_sample(it).unwrap() {
            let x: Vec<DVec3> = rec.prediction.iter().map(|p| p.as_dvec3()).collect();
            let model = ClothModel::new(
                scene.rest.clone(),
                scene.faces.clone(),
                &rec.material,
                false,
            )
            .unwrap();
            // Every vertex free, as the trainer's potential scores them.
            let problem = record_problem(&rec, &model, &[]);
            let solver = problem.terms(&x);
            let ours = rec.energy;
            // Gravity is absolute height (≈ 1 J here); the rest are small: compare each term.
            for (name, a, b) in [
                ("stretching", ours.stretching, solver.stretch),
                ("bending", ours.bending, solver.bend),
                ("inertia", ours.inertia, solver.inertia),
                ("gravity", ours.gravity, solver.gravity),
            ] {
                let tol = 2e-4 * b.abs().max(1e-6) + 1e-9;
                assert!((a - b).abs() <= tol, "{name}: trainer {a:e}, solver {b:e}");
            }
            assert!(
                rec.energy.inertia > 0.0,
                "a learnt step is not exactly ballistic"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&run);
}

#[test]
fn one_iteration_lowers_the_loss_of_its_sample() {
    let run = tmp("descent");
    let mut c = tiny_config();
    c.train.accumulate_after_warmup = false; // frozen normalisers: the same function before and after
    c.train.learning_rate = 3e-4;
    let mut t = trainer(c, &run, false);
    for _ in 0..3 {
        t.iterate().unwrap();
    }
    let it = t.state.iteration;
    let before: f64 = t
        .evaluate_sample(it)
        .unwrap()
        .iter()
        .map(|r| r.energy.total())
        .sum();
    let stats = t.iterate().unwrap();
    assert!(stats.optimised && stats.grad_norm > 0.0);
    assert!(
        (stats.total - before).abs() <= 1e-9 * before.abs().max(1.0),
        "{} vs {before}",
        stats.total
    );
    let after: f64 = t
        .evaluate_sample(it)
        .unwrap()
        .iter()
        .map(|r| r.energy.total())
        .sum();
    assert!(
        after < before,
        "one Adam step on the sample: {before:e} → {after:e}"
    );
    let _ = std::fs::remove_dir_all(&run);
}

#[test]
fn resumed_run_is_bit_identical_to_an_uninterrupted_one() {
    let mut c = tiny_config();
    c.train.iterations = 8;
    c.train.increase_roll_every = 3; // 1, then 2 and 3 rollout steps
    c.train.roll_max = 3;
    c.train.checkpoint_every = 4;
    c.data.material = None; // random materials too
    let a = tmp("straight");
    let mut ta = trainer(c.clone(), &a, false);
    ta.run(false).unwrap();
    // Weights and normalisers by name (record bytes also hold per-process parameter ids).
    let weights = |p: &std::path::Path| {
        let gnn = ClothGnn::load(&p.join("model.bpk"), &burn::tensor::Device::ndarray()).unwrap();
        to_hood_state_dict(&gnn).unwrap()
    };
    let straight = weights(&a);

    let b = tmp("resumed");
    let mut half = c.clone();
    half.train.iterations = 4;
    trainer(half, &b, false).run(false).unwrap();
    // A fresh trainer in the same folder without --resume refuses to overwrite it.
    let set = TrainingSet::from_scene(&square(), c.model.coarse_levels).unwrap();
    let e = GnnTrainer::with_set(c.clone(), set, &b, false)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("--resume"), "{e}");
    let mut tb = trainer(c.clone(), &b, true);
    assert_eq!(tb.state.iteration, 4);
    tb.run(false).unwrap();
    let resumed = weights(&b);
    assert_eq!(straight.len(), resumed.len());
    for (k, v) in &straight {
        assert!(
            resumed[k] == *v,
            "{k}: the resumed model differs from the uninterrupted one"
        );
    }
    // ... and the comparison can fail: a run with another seed differs.
    let d = tmp("other-seed");
    let mut other = c.clone();
    other.runtime.seed = 1;
    trainer(other, &d, false).run(false).unwrap();
    assert!(
        weights(&d) != straight,
        "a different sample stream gives the same model"
    );
    let lines = std::fs::read_to_string(b.join("metrics.jsonl")).unwrap();
    assert_eq!(
        lines.lines().count(),
        8,
        "one record per iteration, none duplicated"
    );
    for r in [a, b, d] {
        let _ = std::fs::remove_dir_all(r);
    }
}

/// Mean incremental potential per frame of a free rollout of `gnn` on the square, f64.
fn rollout_energy(gnn: ClothGnn, frames: usize) -> f64 {
    let scene = square();
    let material = Material::default();
    let mut d = GnnDriver::new(
        gnn,
        scene.rest.clone(),
        &scene.faces,
        scene.pinned.clone(),
        material,
    )
    .unwrap();
    d.start(None, None).unwrap();
    let garment = pica::cloth::garment::Garment::from_f64(
        scene.rest.clone(),
        scene.faces.iter().map(|f| f.map(|v| v as u32)).collect(),
    )
    .unwrap();
    let params = pica::cloth::energy::PotentialParams::default();
    let mut prev = d.positions().to_vec();
    let mut pos = prev.clone();
    let mut sum = 0.0;
    for f in 0..frames {
        d.step(None, None).unwrap();
        let next = d.positions().to_vec();
        assert!(next.iter().all(|p| p.is_finite()), "frame {f} not finite");
        let v: Vec<DVec3> = pos.iter().zip(&prev).map(|(a, b)| *a - *b).collect();
        let (e, _) = pica::cloth::energy::potential_and_gradient(
            &garment, &material, &next, &pos, &v, None, &params,
        )
        .unwrap();
        // Relative to the potential of staying put, so gravity's absolute height cancels.
        let (e0, _) = pica::cloth::energy::potential_and_gradient(
            &garment, &material, &pos, &pos, &v, None, &params,
        )
        .unwrap();
        sum += e.total() - e0.total();
        prev = pos;
        pos = next;
    }
    sum / frames as f64
}

#[test]
fn a_trained_tiny_model_beats_its_untrained_self_on_a_rollout() {
    let run = tmp("learn");
    let mut c = tiny_config();
    // Five blocks instead of HOOD's fifteen (one per level and direction): the same graph,
    // a third of the cost per iteration.
    c.model.architecture = "f,c0|d:c0,c1|d:c1|u:c0,c1|u:f,c0".into();
    c.train.iterations = 200;
    // The loss is flat after ~10 iterations and the run is chaotic late on (rounding alone
    // moves iteration 200's model): at 1e-3 the ratio below came out 0.29 with Burn's ops and
    // 0.85 with pica's host ops (identical to 7 digits for 130 iterations); at 5e-4 0.25 / 0.39,
    // at 2e-3 0.26 / 0.18.
    c.train.learning_rate = 5e-4;
    c.train.increase_roll_every = 40;
    c.train.roll_max = 3;
    let mut t = trainer(c, &run, false);
    for _ in 0..3 {
        t.iterate().unwrap();
    }
    let untrained = t.gnn.clone();
    t.run(false).unwrap();
    let trained = t.gnn.clone();
    // A rollout of the curriculum's length and then some (the warm start + 6 frames).
    let (e_untrained, e_trained) = (rollout_energy(untrained, 6), rollout_energy(trained, 6));
    assert!(
        e_trained < 0.8 * e_untrained,
        "mean step potential: trained {e_trained:e} J, untrained {e_untrained:e} J"
    );
    let _ = std::fs::remove_dir_all(&run);
}

/// The step potential of `rec`'s state, as the implicit solver writes it (no body: the square).
fn record_problem<'a>(
    rec: &pica::cloth::gnn::train::StepRecord,
    model: &'a ClothModel,
    pinned: &[usize],
) -> StepProblem<'a> {
    let x_t: Vec<DVec3> = rec.x_t.iter().map(|p| p.as_dvec3()).collect();
    let x_prev: Vec<DVec3> = rec.x_prev.iter().map(|p| p.as_dvec3()).collect();
    let n = x_t.len();
    let mut free = vec![true; n];
    for &p in pinned {
        free[p] = false;
    }
    StepProblem {
        model,
        inertia_target: x_t
            .iter()
            .zip(&x_prev)
            .map(|(a, b)| 2.0 * *a - *b)
            .collect(),
        dt: rec.timestep,
        gravity: rec.params.gravity,
        penalty: Penalty {
            weight: rec.params.collision.weight,
            margin: rec.params.collision.eps,
        },
        contacts: vec![None; n],
        face_contacts: Vec::new(),
        friction: vec![None; n],
        free,
    }
}

fn target_config() -> GnnTrainConfig {
    let mut c = tiny_config();
    c.loss.solver_target_weight = 1.0;
    c.loss.energy_weight = 0.0;
    c
}

#[test]
fn the_solver_target_is_the_minimiser_of_the_steps_own_potential() {
    // x* must be a stationary point of the very potential HOOD's loss evaluates (the free
    // vertices' gradient ≈ 0, far below the network's), lower in energy than the prediction, and
    // the pinned vertices must sit where the prediction puts them.
    let run = tmp("teacher");
    let mut t = trainer(target_config(), &run, false);
    for _ in 0..4 {
        t.iterate().unwrap();
    }
    let scene = square();
    let mut checked = 0;
    for it in [4, 5, 6] {
        for rec in t.evaluate_sample(it).unwrap() {
            let target = rec.solver_target.clone().expect("the target term is on");
            let model = ClothModel::new(
                scene.rest.clone(),
                scene.faces.clone(),
                &rec.material,
                false,
            )
            .unwrap();
            let problem = record_problem(&rec, &model, &scene.pinned);
            let xs: Vec<DVec3> = target.iter().map(|p| p.as_dvec3()).collect();
            let xp: Vec<DVec3> = rec.prediction.iter().map(|p| p.as_dvec3()).collect();
            let free_norm = |x: &[DVec3]| {
                let mut g = vec![DVec3::ZERO; x.len()];
                problem.gradient(x, &mut g);
                (0..x.len())
                    .filter(|i| !scene.pinned.contains(i))
                    .map(|i| g[i].length())
                    .fold(0.0f64, f64::max)
            };
            let (g_star, g_pred) = (free_norm(&xs), free_norm(&xp));
            assert!(
                g_star < 1e-3 * g_pred && g_star < 1e-3,
                "max free |∇E|: at x* {g_star:e} N, at the prediction {g_pred:e} N"
            );
            // x* is stored in f32: compare with a tolerance of its rounding.
            assert!(
                problem.energy(&xs) <= problem.energy(&xp) + 1e-6,
                "E(x*) {} > E(prediction) {}",
                problem.energy(&xs),
                problem.energy(&xp)
            );
            for &p in &scene.pinned {
                assert!((target[p] - rec.prediction[p]).length() < 1e-6);
            }
            checked += 1;
        }
    }
    assert!(checked >= 3);
    let _ = std::fs::remove_dir_all(&run);
}

fn mean_target_distance(records: &[pica::cloth::gnn::train::StepRecord], pinned: &[usize]) -> f64 {
    let mut sum = 0.0;
    let mut n = 0;
    for rec in records {
        let target = rec.solver_target.as_ref().unwrap();
        for (i, (a, b)) in rec.prediction.iter().zip(target).enumerate() {
            if !pinned.contains(&i) {
                sum += (*a - *b).length() as f64;
                n += 1;
            }
        }
    }
    sum / n as f64
}

#[test]
fn the_solver_target_term_moves_the_prediction_toward_the_minimiser() {
    // With the potential's weight at 0 the loss is the target term alone: its reported value
    // and distance match the sample, and a few Adam steps on one sample bring the prediction
    // closer to x*.
    let run = tmp("target-descent");
    let mut c = target_config();
    c.train.accumulate_after_warmup = false;
    c.train.learning_rate = 3e-3;
    let mut t = trainer(c, &run, false);
    for _ in 0..3 {
        t.iterate().unwrap();
    }
    let pinned = square().pinned;
    let it = t.state.iteration;
    let before = mean_target_distance(&t.evaluate_sample(it).unwrap(), &pinned);
    let stats = t.iterate().unwrap();
    assert!(stats.optimised && stats.target > 0.0);
    assert!(
        (stats.target_distance - before).abs() <= 1e-6 * before,
        "reported {} vs {before}",
        stats.target_distance
    );
    // The loss is the target term alone.
    assert!((stats.total - stats.target).abs() <= 1e-9 * stats.target.max(1.0));
    // Repeat the same sample: an optimiser step each time on the same state.
    for _ in 0..11 {
        t.state.iteration = it;
        t.iterate().unwrap();
    }
    let after = mean_target_distance(&t.evaluate_sample(it).unwrap(), &pinned);
    assert!(
        after < 0.75 * before,
        "mean distance to x*: {before:e} m → {after:e} m after 12 steps on the sample"
    );
    let _ = std::fs::remove_dir_all(&run);
}

#[test]
fn a_run_can_start_from_a_saved_model_and_refuses_another_architecture() {
    let run = tmp("init-src");
    let mut t = trainer(tiny_config(), &run, false);
    for _ in 0..4 {
        t.iterate().unwrap();
    }
    let saved = run.join("init.bpk");
    t.gnn.save(&saved).unwrap();
    let reference = t.evaluate_sample(7).unwrap();

    let mut c = tiny_config();
    c.train.init_model = Some(saved.clone());
    let run2 = tmp("init-dst");
    let mut t2 = trainer(c.clone(), &run2, false);
    let started = t2.evaluate_sample(7).unwrap();
    assert_eq!(reference.len(), started.len());
    for (a, b) in reference.iter().zip(&started) {
        assert_eq!(
            a.prediction, b.prediction,
            "the same weights and normalisers"
        );
    }

    c.model.latent_size = 16;
    let run3 = tmp("init-bad");
    let set = TrainingSet::from_scene(&square(), c.model.coarse_levels).unwrap();
    let err = GnnTrainer::with_set(c, set, &run3, false)
        .err()
        .expect("a model of another width is refused")
        .to_string();
    assert!(
        err.contains("init.bpk") && err.contains("init_model"),
        "{err}"
    );
    for d in [run, run2, run3] {
        let _ = std::fs::remove_dir_all(&d);
    }
}

#[test]
fn both_loss_weights_at_zero_are_refused() {
    let text = "[loss]\nenergy_weight = 0.0\nsolver_target_weight = 0.0\n";
    let path = std::path::Path::new("gnn-zero.toml");
    let err = pica::config::parse_config::<GnnTrainConfig>(path, text, &[])
        .expect_err("refused")
        .to_string();
    assert!(
        err.contains("gnn-zero.toml") && err.contains("energy_weight"),
        "{err}"
    );
    let ok = pica::config::parse_config::<GnnTrainConfig>(
        path,
        text,
        &["loss.solver_target_weight=1.0".into()],
    );
    assert!(ok.is_ok(), "{:?}", ok.err());
}

/// Training data on the CC0 test body: `shapes` shapes, one 16-frame walk, one small garment
/// per family.
fn small_cc0_config(shapes: usize) -> GnnTrainConfig {
    let mut c = GnnTrainConfig::default();
    c.data.body = "assets/body/makehuman-test.npz".into();
    c.data.body_faces = 0;
    c.data.shapes = shapes;
    c.data.motions = vec!["walk".into()];
    c.data.motion_frames = 16;
    c.data.amplitudes = vec![1.0];
    c.data.variants = 1;
    c.data.segments = 16;
    c.data.rows = 5;
    c
}

#[test]
fn training_set_from_the_cc0_body_poses_garments_by_lbs() {
    let c = small_cc0_config(2);
    let set = TrainingSet::build(&c.data, 11, c.model.coarse_levels).unwrap();
    assert_eq!(set.motions.len(), 2);
    assert_eq!(set.garments.len(), 4, "2 shapes × (skirt, top)");
    assert_eq!(set.cases.len(), 4);
    for case in &set.cases {
        let g = &set.garments[case.garment];
        let m = &set.motions[case.motion];
        assert_eq!(g.shape, m.shape, "a garment is posed on its own body shape");
        assert_eq!(case.cloth_frames.len(), 16);
        assert!(!g.pinned.is_empty(), "{}: a pinned waistband", g.name);
        // The motions start at the rest pose: frame 0 of the LBS garment is its rest shape.
        let rest = &g.garment.rest;
        let err = case.cloth_frames[0]
            .iter()
            .zip(rest)
            .map(|(a, b)| (a.as_dvec3() - *b).length())
            .fold(0.0, f64::max);
        assert!(
            err < 1e-4,
            "{}: LBS at the rest pose moved a vertex by {err} m",
            g.name
        );
        // ... and it moves with the body later on.
        let moved = case.cloth_frames[15]
            .iter()
            .zip(rest)
            .map(|(a, b)| (a.as_dvec3() - *b).length())
            .fold(0.0, f64::max);
        assert!(
            moved > 5e-3,
            "{}: the walk moves the garment ({moved} m)",
            g.name
        );
    }
    // The second shape differs from the first.
    let d = set.motions[0].frames[0]
        .iter()
        .zip(&set.motions[1].frames[0])
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0f32, f32::max);
    assert!(
        d > 1e-3,
        "random shape coefficients change the body ({d} m)"
    );

    // Samples are reproducible per iteration, within the rollout's frames and HOOD's ranges.
    let t = &c.train;
    let steps = (c.model.initial_timestep, c.model.regular_timestep);
    for it in [0usize, 7, 12_000] {
        let a = Sample::draw(&set, t, 5, it, steps).unwrap();
        let b = Sample::draw(&set, t, 5, it, steps).unwrap();
        assert_eq!(a.pos, b.pos);
        assert_eq!(a.material, b.material);
        assert_eq!(a.steps.len(), t.roll_steps(it));
        let last = a.steps.last().unwrap();
        assert!(last.body[2] < 16 && last.target.unwrap_or(0) < 16);
        for (v, (lo, hi)) in a.material.to_array().into_iter().zip(MATERIAL_RANGES) {
            assert!(
                v >= lo * 0.999 && v <= hi * 1.001,
                "{v} outside [{lo}, {hi}]"
            );
        }
        if a.warm_start {
            assert_eq!(a.prev, a.pos, "the warm start has zero velocity");
            assert!(a.steps[0].target.is_none() && a.steps[0].body == [a.start; 3]);
            assert!((a.steps[0].timestep - 1.0 / 3.0).abs() < 1e-12);
        }
    }
    // Noise: σ = 3 mm on the free vertices only.
    let s = Sample::draw(&set, t, 5, 1, steps).unwrap();
    let case = &set.cases[s.case];
    let g = &set.garments[case.garment];
    let lbs: &Vec<Vec3> = &case.cloth_frames[s.start];
    let d: Vec<f32> = s
        .pos
        .iter()
        .zip(lbs)
        .map(|(a, b)| (*a - *b).length())
        .collect();
    for &v in &g.pinned {
        assert_eq!(d[v], 0.0, "pinned vertex {v} got noise");
    }
    let free: Vec<f32> = (0..d.len())
        .filter(|v| !g.pinned.contains(v))
        .map(|v| d[v])
        .collect();
    let rms = (free.iter().map(|x| x * x).sum::<f32>() / free.len() as f32).sqrt();
    // |n| of a 3-D Gaussian with σ per axis has RMS σ√3.
    assert!(
        (rms / (3e-3 * 3f32.sqrt()) - 1.0).abs() < 0.2,
        "noise RMS {rms}"
    );
}

#[test]
fn hood_material_sampling_covers_the_ranges() {
    let lo = sample_material([0.0; 4]).to_array();
    let hi = sample_material([1.0 - 1e-12; 4]).to_array();
    for k in 0..4 {
        let (a, b) = MATERIAL_RANGES[k];
        assert!((lo[k] / a - 1.0).abs() < 1e-5 && (hi[k] / b - 1.0).abs() < 1e-5);
    }
    // μ and k are log-uniform: the midpoint is the geometric mean; density and λ uniform.
    let mid = sample_material([0.5; 4]).to_array();
    let (d, mu, lam, k) = (
        MATERIAL_RANGES[0],
        MATERIAL_RANGES[1],
        MATERIAL_RANGES[2],
        MATERIAL_RANGES[3],
    );
    assert!((mid[0] / (0.5 * (d.0 + d.1)) - 1.0).abs() < 1e-5);
    assert!((mid[1] / (mu.0 * mu.1).sqrt() - 1.0).abs() < 1e-4);
    assert!((mid[2] / (0.5 * (lam.0 + lam.1)) - 1.0).abs() < 1e-5);
    assert!((mid[3] / (k.0 * k.1).sqrt() - 1.0).abs() < 1e-4);
}

#[test]
fn solver_tracks_start_samples_from_settled_states_and_are_cached() {
    use pica::cloth::gnn::train::add_solver_tracks;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let mut c = small_cc0_config(1);
    c.data.solver_cases = 2;
    c.data.solver_settle_frames = 4;
    let dir = tmp("solver-tracks");
    let cache = dir.join("solver_states.npz");
    let build = || TrainingSet::build(&c.data, 11, c.model.coarse_levels).unwrap();
    let simulated = AtomicUsize::new(0);
    let count = || {
        simulated.fetch_add(1, Ordering::Relaxed);
    };
    let mut set = build();
    assert_eq!(set.cases.len(), 2);
    add_solver_tracks(&mut set, &c.data, 11, Some(&cache), count).unwrap();
    assert_eq!(simulated.load(Ordering::Relaxed), 2);
    assert_eq!(set.solver_tracks.len(), 2);
    for track in &set.solver_tracks {
        let case = &set.cases[track.case];
        let g = &set.garments[case.garment];
        assert_eq!(track.frames.len(), case.cloth_frames.len());
        for (t, (x, lbs)) in track.frames.iter().zip(&case.cloth_frames).enumerate() {
            assert!(x.iter().all(|p| p.is_finite()), "frame {t} is finite");
            // The waistband follows its LBS targets exactly.
            for &v in &g.pinned {
                assert!(
                    (x[v] - lbs[v]).length() < 1e-6,
                    "{}: pin {v} at frame {t}",
                    g.name
                );
            }
        }
        // The free cloth is a simulated state, not the LBS garment: it has settled under
        // gravity during the static frames (lower on average) and differs from LBS.
        let free: Vec<usize> = (0..g.garment.rest.len())
            .filter(|v| !g.pinned.contains(v))
            .collect();
        let mean_y = |x: &[Vec3]| free.iter().map(|&v| x[v].y).sum::<f32>() / free.len() as f32;
        let sag = mean_y(&case.cloth_frames[0]) - mean_y(&track.frames[0]);
        assert!(sag > 1e-4, "{}: the solver state sags by {sag} m", g.name);
    }

    // A second build reads the cache instead of simulating, and gets the same tracks.
    let again = AtomicUsize::new(0);
    let mut set2 = build();
    add_solver_tracks(&mut set2, &c.data, 11, Some(&cache), || {
        again.fetch_add(1, Ordering::Relaxed);
    })
    .unwrap();
    assert_eq!(again.load(Ordering::Relaxed), 0, "read from the cache");
    assert_eq!(set2.solver_tracks, set.solver_tracks);
    // Another [data] table does not reuse it.
    let mut d2 = c.data.clone();
    d2.solver_settle_frames = 2;
    let mut set3 = build();
    add_solver_tracks(&mut set3, &d2, 11, Some(&cache), || {
        again.fetch_add(1, Ordering::Relaxed);
    })
    .unwrap();
    assert_eq!(
        again.load(Ordering::Relaxed),
        2,
        "a stale cache is simulated again"
    );

    // With solver_start_probability = 1 every sample starts from a solver state with the
    // solver's velocity: regular steps, no warm start.
    let mut t = c.train.clone();
    t.solver_start_probability = 1.0;
    t.noise = 0.0;
    let steps = (c.model.initial_timestep, c.model.regular_timestep);
    for it in [0usize, 5, 2500] {
        let s = Sample::draw(&set, &t, 5, it, steps).unwrap();
        let k = s.solver_track.expect("a solver start");
        let track = &set.solver_tracks[k];
        assert_eq!(s.case, track.case);
        assert!(!s.warm_start);
        assert_eq!(s.pos, track.frames[s.start]);
        assert_eq!(s.prev, track.frames[s.start - 1]);
        assert!(s.steps.iter().all(|f| f.target.is_some()));
        assert_eq!(s.steps[0].body, [s.start - 1, s.start, s.start + 1]);
    }
    // ... and with 0, none does.
    t.solver_start_probability = 0.0;
    for it in [0usize, 5, 2500] {
        assert!(
            Sample::draw(&set, &t, 5, it, steps)
                .unwrap()
                .solver_track
                .is_none()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_shipped_training_config_writes_out_every_key() {
    // configs/gnn-train.toml is the shipped model's recipe: a key it leaves out would silently
    // take HOOD's value (`GnnTrainConfig::default()`), so it must name every one.
    let path = common_root().join("configs/gnn-train.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let file: toml::Table = toml::from_str(&text).unwrap();
    let all: toml::Table =
        toml::from_str(&toml::to_string(&GnnTrainConfig::default()).unwrap()).unwrap();
    for (table, keys) in &all {
        let keys = keys.as_table().unwrap();
        let written = file
            .get(table)
            .and_then(|t| t.as_table())
            .unwrap_or_else(|| panic!("[{table}] missing from {}", path.display()));
        for key in keys.keys() {
            assert!(
                written.contains_key(key),
                "{table}.{key} missing from {}",
                path.display()
            );
        }
    }
    // ... and it loads.
    let _: GnnTrainConfig = pica::config::load_config(&path, &[]).unwrap();
}

fn common_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `pica cloth gnn train` killed with SIGKILL between checkpoints, then `--resume`d: the same
/// weights as an uninterrupted run, one metrics record per iteration (issue #17).
#[test]
fn a_sigkilled_gnn_training_resumes_to_the_uninterrupted_weights() {
    let mut c = small_cc0_config(1);
    c.model = GnnConfig {
        latent_size: 8,
        seed: 5,
        ..GnnConfig::hood_postcvpr()
    };
    c.data.solver_cases = 0;
    c.train.iterations = 16;
    c.train.warmup_iterations = 3;
    c.train.checkpoint_every = 4;
    c.train.log_every = 1;
    let dir = tmp("sigkill");
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("config.toml");
    std::fs::write(&config, toml::to_string(&c).unwrap()).unwrap();
    let exe = env!("CARGO_BIN_EXE_pica");
    let train = |run: &std::path::Path| {
        let mut cmd = std::process::Command::new(exe);
        cmd.args(["cloth", "gnn", "train", "--config"])
            .arg(&config)
            .arg("--out")
            .arg(run)
            .current_dir(crate::common::root())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null());
        cmd
    };
    let straight = dir.join("straight");
    assert!(train(&straight).status().unwrap().success());
    let killed = dir.join("killed");
    let (status, kept_at) = crate::common::sigkill_after_first_checkpoint(train(&killed), &killed);
    assert!(
        !status.success() || kept_at == 16,
        "killed before the end (checkpoint {kept_at})"
    );
    let out = std::process::Command::new(exe)
        .args(["cloth", "gnn", "train", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&killed)
        .arg("--resume")
        .current_dir(crate::common::root())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let weights = |p: &std::path::Path| {
        let gnn = ClothGnn::load(&p.join("model.bpk"), &burn::tensor::Device::ndarray()).unwrap();
        to_hood_state_dict(&gnn).unwrap()
    };
    let (a, b) = (weights(&straight), weights(&killed));
    assert_eq!(a.len(), b.len());
    for (k, v) in &a {
        assert!(
            b[k] == *v,
            "{k}: the resumed model differs (resumed from {kept_at})"
        );
    }
    let records = std::fs::read_to_string(killed.join("metrics.jsonl")).unwrap();
    assert_eq!(
        records.lines().count(),
        16,
        "one record per iteration, none twice"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `[model] settle_warm_start`: the step after a warm start begins at rest (its previous
/// positions are its positions, so its velocity is 0); HOOD's convention (off) carries the warm
/// step's displacement into it.
#[test]
fn settle_warm_start_leaves_the_cloth_at_rest_after_the_warm_step() {
    for settle in [false, true] {
        let mut c = tiny_config();
        c.model.settle_warm_start = settle;
        c.train.increase_roll_every = 1;
        c.train.roll_max = 2;
        c.train.noise = 0.0;
        let run = tmp(&format!("settle-{settle}"));
        let mut t = trainer(c, &run, false);
        for _ in 0..3 {
            t.iterate().unwrap(); // the normaliser warm-up
        }
        // The static square's target accelerations are 0; an output scale of 1 mm instead.
        t.gnn.normalizers.output.acc_sum = vec![0.0; 3];
        t.gnn.normalizers.output.acc_sum_squared =
            vec![1e-6 * t.gnn.normalizers.output.acc_count; 3];
        let recs = t.evaluate_sample(5).unwrap();
        assert_eq!(recs.len(), 2, "a warm step and a regular one");
        assert!(
            recs[0].timestep > recs[1].timestep,
            "the first step is the warm start"
        );
        let pinned = square().pinned;
        let moved = recs[1]
            .x_t
            .iter()
            .zip(&recs[1].x_prev)
            .enumerate()
            .filter(|(v, _)| !pinned.contains(v))
            .map(|(_, (a, b))| (*a - *b).length())
            .fold(0.0f32, f32::max);
        if settle {
            assert_eq!(moved, 0.0, "the regular step starts with a velocity");
        } else {
            assert!(
                moved > 1e-6,
                "HOOD's convention carries the warm step: {moved}"
            );
        }
        let _ = std::fs::remove_dir_all(&run);
    }
}
