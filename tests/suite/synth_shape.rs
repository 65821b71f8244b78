//! `pica synth` with a body shape (`subject.betas`): the capture's body parameters carry the
//! betas and pose the shaped body (checked against `shapedirs · β` computed here), the garments
//! are fitted to the shaped rest body (and a garment fitted to the unshaped body would be
//! inside it), zero betas reproduce the default capture byte for byte, and bad betas give
//! errors naming `subject.betas`.

use crate::common;
use crate::synth_capture::{TINY, scratch, tiny, tiny_config, without_timings};

use glam::{DVec3, Vec3};
use pica::body::BodyModel;
use pica::cloth::energy::contact::BodySurface;
use pica::cloth::eval::penetration_fraction;
use pica::io::npz::NpzArchive;
use pica::synth::capture::subject::{Subject, garment_on_shape};
use pica::synth::capture::{SynthConfig, SynthReport, generate};
use pica::synth::motion::smpl_params::smplx_to_model;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The tiny config's body (not decimated: `body_faces = 0`).
const BODY: &str = "assets/body/makehuman-test.npz";
/// Index of the weight direction in the shipped MakeHuman shape space (gender, weight, muscle,
/// height).
const WEIGHT: usize = 1;
/// The weight coefficient of the shaped capture. On the test body the weight direction moves
/// the hips-to-waist surface outwards by a median 8 mm per unit (12 mm at the widest sector),
/// so at 2 the body's hips are about 2 cm wider all round: more than the skirt's 8 mm
/// clearance, a body a skirt fitted to the template would not fit.
const W: f32 = 2.0;
/// Depth (m) that counts as clearly inside.
const DEEP: f64 = 0.005;
const SHAPED_SET: &str = "subject.betas=[0.0, 2.0]";

/// The tiny capture with the weight direction at [`W`], generated once for the file.
fn shaped() -> &'static (PathBuf, SynthReport) {
    static DIR: OnceLock<(PathBuf, SynthReport)> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("shape-weight");
        let report =
            generate(&tiny_config(&[SHAPED_SET]), &dir, false).expect("shaped capture generates");
        (dir, report)
    })
}

fn body_model() -> BodyModel {
    BodyModel::load_npz(BODY).unwrap()
}

/// The betas of the shaped capture, one per shape direction of `model`.
fn shaped_betas(model: &BodyModel) -> Vec<f32> {
    let mut b = vec![0.0; model.num_betas()];
    b[WEIGHT] = W;
    b
}

/// `v_template + Σ_s β_s S_s`, computed here in f64 (independently of the library).
fn shaped_rest(model: &BodyModel, betas: &[f32]) -> Vec<DVec3> {
    (0..model.vertex_count())
        .map(|v| {
            let mut p = [0.0f64; 3];
            for (k, pk) in p.iter_mut().enumerate() {
                *pk = model.v_template[[v, k]] as f64;
                for (s, &b) in betas.iter().enumerate() {
                    *pk += b as f64 * model.shapedirs[[v, k, s]] as f64;
                }
            }
            DVec3::from(p)
        })
        .collect()
}

/// Fraction of `points` whose signed distance to the body surface (`positions`, `faces`) is
/// below `eps`: inside it for `eps = 0` (as `pica eval` scores the clothing), more than `−eps`
/// deep for `eps < 0`.
fn inside_fraction(points: &[Vec3], positions: &[DVec3], faces: &[[u32; 3]], eps: f64) -> f64 {
    let surface = BodySurface::new(positions, faces).unwrap();
    let pts: Vec<DVec3> = points.iter().map(|p| p.as_dvec3()).collect();
    penetration_fraction(&pts, surface, eps)
}

/// Frame `t` of a `(T, V, 3)` array as points.
fn frame(npz: &mut NpzArchive, name: &str, t: usize) -> Vec<DVec3> {
    let a = npz.f32(name).unwrap();
    (0..a.shape()[1])
        .map(|j| {
            DVec3::new(
                a[[t, j, 0]] as f64,
                a[[t, j, 1]] as f64,
                a[[t, j, 2]] as f64,
            )
        })
        .collect()
}

fn params_of(dir: &Path, file: &str, model: &BodyModel) -> pica::body::BodySequence {
    pica::body::load_smpl_params(dir.join(file))
        .and_then(|s| smplx_to_model(&s, model))
        .unwrap()
}

fn max_distance(a: &[DVec3], b: &[DVec3]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f64::max)
}

#[test]
fn shaped_capture_writes_its_betas_and_poses_the_shaped_body() {
    let (dir, _) = shaped();
    let (flat_dir, _) = tiny();
    let model = BodyModel::load_npz(dir.join("body_model.npz")).unwrap();
    // The written model is the unshaped one (its shape space intact): the shape is in the
    // parameters.
    let source = body_model();
    assert_eq!(model.v_template, source.v_template);
    assert_eq!(model.shapedirs, source.shapedirs);
    assert_eq!(model.num_betas(), 4);
    let betas = shaped_betas(&model);
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    for file in ["smpl_params.npz", "ground_truth/smpl_params.npz"] {
        let raw = pica::body::load_smpl_params(dir.join(file)).unwrap();
        assert_eq!(raw.betas(), &betas[..], "{file}");
        assert_eq!(params_of(dir, file, &model).betas(), &betas[..], "{file}");
        // The default capture's are zero.
        assert_eq!(
            params_of(flat_dir, file, &model).betas(),
            &[0.0; 4],
            "{file}"
        );
    }
    let params = params_of(dir, "smpl_params.npz", &model);
    let flat = params_of(flat_dir, "smpl_params.npz", &model);
    // Frame 0 is the rest pose in both captures: the posed bodies differ by exactly the shape
    // offset shapedirs · β.
    let expected = shaped_rest(&model, &betas);
    let template = shaped_rest(&model, &[]);
    let posed = |p: &pica::body::BodyParams| -> Vec<DVec3> {
        pica::body::posed_mesh(&model, p, &device)
            .unwrap()
            .positions
            .iter()
            .map(|p| p.as_dvec3())
            .collect()
    };
    let shaped0 = posed(&params.frame(0).unwrap());
    let flat0 = posed(&flat.frame(0).unwrap());
    let mut largest = 0.0f64;
    for v in 0..model.vertex_count() {
        let offset = expected[v] - template[v];
        largest = largest.max(offset.length());
        let d = (shaped0[v] - flat0[v]) - offset;
        assert!(
            d.length() < 2e-5,
            "vertex {v}: posed difference {} vs shape offset {offset}",
            shaped0[v] - flat0[v]
        );
    }
    assert!(largest > 0.03, "the shape offset is only {largest} m");
    // The ground-truth body (what the images and the cloth simulation see) is that body: the
    // shaped rest body at frame 0, the written parameters posed (with their betas) after it,
    // and not the unshaped body in the same pose.
    let mut npz = NpzArchive::open(dir.join("ground_truth/cloth.npz")).unwrap();
    let gt0 = frame(&mut npz, "body_positions", 0);
    assert!(max_distance(&gt0, &expected) < 2e-5);
    for t in [3usize, 7] {
        let gt = frame(&mut npz, "body_positions", t);
        let p = params.frame(t).unwrap();
        assert!(max_distance(&posed(&p), &gt) < 1e-4, "frame {t}");
        let mut unshaped = p.clone();
        unshaped.betas = vec![0.0; 4];
        let off = max_distance(&posed(&unshaped), &gt);
        assert!(
            off > 0.02,
            "frame {t}: the betas move the posed body by only {off} m"
        );
    }
}

#[test]
fn zero_betas_give_the_default_capture_bytes() {
    let dir = scratch("shape-zero");
    generate(
        &tiny_config(&["subject.betas=[0.0, 0.0, 0.0, 0.0]"]),
        &dir,
        false,
    )
    .unwrap();
    let (a, b) = (common::all_files(&dir), common::all_files(&tiny().0));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (path, bytes) in &a {
        if path == Path::new("synth.json") {
            // Only the config entry says that zeros were given.
            let (mut x, y) = (without_timings(bytes), without_timings(&b[path]));
            assert_eq!(
                x["config"]["subject"]["betas"],
                serde_json::json!([0.0, 0.0, 0.0, 0.0])
            );
            assert!(y["config"]["subject"].get("betas").is_none());
            x["config"]["subject"]
                .as_object_mut()
                .unwrap()
                .remove("betas");
            assert_eq!(x, y);
        } else {
            assert!(bytes == &b[path], "{} differs", path.display());
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn garment_is_fitted_outside_the_shaped_body() {
    let (dir, report) = shaped();
    let (flat_dir, _) = tiny();
    let model = body_model();
    let body = shaped_rest(&model, &shaped_betas(&model));
    let template = shaped_rest(&model, &[]);
    let faces = &model.faces;
    let rest = |d: &Path| {
        pica::geometry::read_obj(&d.join("garment_template.obj"))
            .unwrap()
            .mesh
            .positions
    };
    // The cloth's start state, the skirt fitted to the shaped rest body, is outside it …
    let skirt = rest(dir);
    let inside = inside_fraction(&skirt, &body, faces, 0.0);
    assert!(inside <= 0.01, "{:.1}% of the skirt inside", 100.0 * inside);
    // … and so is the settled drape of frame 0 on the ground-truth body; the solver keeps it
    // outside through both motions.
    let mut npz = NpzArchive::open(dir.join("ground_truth/cloth.npz")).unwrap();
    let cloth0: Vec<Vec3> = frame(&mut npz, "cloth_positions", 0)
        .iter()
        .map(|p| p.as_vec3())
        .collect();
    let inside0 = inside_fraction(&cloth0, &frame(&mut npz, "body_positions", 0), faces, 0.0);
    assert!(inside0 <= 0.01, "{:.1}% of frame 0 inside", 100.0 * inside0);
    for s in [&report.train, &report.heldout] {
        assert!(s.penetration.max_cloth_depth <= 3e-3, "{:?}", s.penetration);
    }
    // Teeth: the default capture's skirt, fitted to the unshaped template, clears the template
    // but not the heavier body: its waistband ring (pinned, so the pins would hold it there
    // through the whole motion) cuts into the waist. Below the waist the skirt hangs straight
    // from the widest part of the hips and clear of the thighs, so the skirt as a whole is only
    // a few percent inside, not mostly: the waistband carries the test.
    let segs = tiny_config(&[]).garment.segments;
    let flat_skirt = rest(flat_dir);
    assert!(inside_fraction(&flat_skirt, &template, faces, 0.0) <= 0.01);
    let wrong = inside_fraction(&flat_skirt, &body, faces, 0.0);
    let (band, flat_band) = (&skirt[..segs], &flat_skirt[..segs]);
    let band_inside = inside_fraction(flat_band, &body, faces, 0.0);
    let band_deep = inside_fraction(flat_band, &body, faces, -DEEP);
    eprintln!(
        "skirt inside the shaped body: fitted to it {:.1}% (waistband {:.1}%), fitted to the \
         template {:.1}% (waistband {:.1}%, more than {} mm deep {:.1}%)",
        100.0 * inside,
        100.0 * inside_fraction(band, &body, faces, 0.0),
        100.0 * wrong,
        100.0 * band_inside,
        1e3 * DEEP,
        100.0 * band_deep
    );
    assert_eq!(inside_fraction(band, &body, faces, 0.0), 0.0);
    assert!(
        wrong >= 0.03 && band_inside >= 0.25 && band_deep >= 0.1,
        "the unshaped skirt is only {:.1}% inside the shaped body (waistband {:.1}%, deep \
         {:.1}%): the test has no teeth",
        100.0 * wrong,
        100.0 * band_inside,
        100.0 * band_deep
    );
    // The shaped skirt is wider at the waist ring.
    let radius = |m: &[Vec3]| m.iter().take(segs).map(|p| p.x.hypot(p.z)).sum::<f32>();
    assert!(radius(&skirt) > radius(&flat_skirt) + segs as f32 * 0.01);
}

/// [`Subject::build`] of the tiny config with the `garment` overrides, with and without the
/// weight shape: the fraction of the garment inside the shaped body when it is fitted to the
/// shaped body and when it is fitted to the template.
fn subject_fractions(garment: &[&str]) -> (f64, f64) {
    let with: Vec<&str> = garment.iter().copied().chain([SHAPED_SET]).collect();
    let cfg = tiny_config(&with);
    let flat_cfg = tiny_config(garment);
    let subject = Subject::build(&cfg.subject, &cfg.garment).unwrap();
    let flat = Subject::build(&flat_cfg.subject, &flat_cfg.garment).unwrap();
    let model = body_model();
    let body = shaped_rest(&model, &shaped_betas(&model));
    // The subject's shaped model is the shaped rest body, its skeleton regressed from it.
    assert_eq!(subject.betas, shaped_betas(&model));
    for (v, p) in body.iter().enumerate() {
        let r = subject.shaped.v_template.row(v);
        assert!((DVec3::new(r[0] as f64, r[1] as f64, r[2] as f64) - *p).length() < 1e-6);
    }
    let joints = subject.shaped.rest_joints();
    let j = model.j_regressor.row(0);
    let root = j
        .iter()
        .zip(&body)
        .fold(DVec3::ZERO, |a, (w, p)| a + *w as f64 * *p);
    assert!(
        (DVec3::new(
            joints[[0, 0]] as f64,
            joints[[0, 1]] as f64,
            joints[[0, 2]] as f64
        ) - root)
            .length()
            < 1e-5
    );
    assert_eq!(subject.body.v_template, model.v_template);
    (
        inside_fraction(&subject.garment.rest().positions, &body, &model.faces, 0.0),
        inside_fraction(&flat.garment.rest().positions, &body, &model.faces, 0.0),
    )
}

#[test]
fn top_and_obj_garments_follow_the_shape() {
    let (right, wrong) = subject_fractions(&["garment.kind=\"top\""]);
    eprintln!(
        "top inside the shaped body: fitted to it {:.1}%, to the template {:.1}%",
        100.0 * right,
        100.0 * wrong
    );
    assert!(right <= 0.01, "{:.1}% of the top inside", 100.0 * right);
    assert!(wrong >= 0.15, "unshaped top {:.1}% inside", 100.0 * wrong);
    // The OBJ garment (the CC0 helper skirt, modelled on the template) is moved with the body.
    let (right, wrong) = subject_fractions(&["garment.kind=\"obj\""]);
    let model = body_model();
    let template = shaped_rest(&model, &[]);
    let obj = pica::geometry::read_obj(Path::new("assets/garments/skirt.obj")).unwrap();
    let on_template = inside_fraction(&obj.mesh.positions, &template, &model.faces, 0.0);
    eprintln!(
        "OBJ skirt inside: on the template {:.1}%; inside the shaped body: moved {:.1}%, unmoved {:.1}%",
        100.0 * on_template,
        100.0 * right,
        100.0 * wrong
    );
    assert!(right <= on_template + 0.02, "{right} vs {on_template}");
    assert!(wrong >= on_template + 0.15, "{wrong} vs {on_template}");
    // Zero betas leave an OBJ garment exactly as it is.
    let same = garment_on_shape(obj.clone(), &model, &[0.0; 4]).unwrap();
    assert_eq!(same, obj);
}

fn shape_error(cfg: &SynthConfig, name: &str) -> String {
    generate(cfg, &scratch(name), false)
        .expect_err("bad betas must be refused")
        .to_string()
}

#[test]
fn bad_betas_give_errors_naming_subject_betas() {
    // More coefficients than the body has shape directions: the count and S are named.
    let cfg = tiny_config(&["subject.betas=[0.0, 1.0, 0.0, 0.0, 0.5]"]);
    let e = shape_error(&cfg, "shape-five");
    assert!(
        e.contains("subject.betas") && e.contains("got 5") && e.contains("at most 4"),
        "{e}"
    );
    // Non-finite values parse as TOML (`nan`, `inf`) and are refused on load, naming the file.
    for set in [
        "subject.betas=[0.0, nan]",
        "subject.betas=[inf]",
        "subject.betas=[-inf, 0.0]",
    ] {
        let o = vec![set.to_string()];
        let e = SynthConfig::load(Some(Path::new(TINY)), &o)
            .expect_err("non-finite betas must be refused")
            .to_string();
        assert!(
            e.contains("subject.betas") && e.contains(TINY),
            "--set {set}: {e}"
        );
    }
    // The same from a config file.
    let dir = scratch("shape-nan");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("nan.toml");
    let text = std::fs::read_to_string(TINY)
        .unwrap()
        .replace("[subject]\n", "[subject]\nbetas = [0.0, nan]\n");
    assert!(text.contains("betas = [0.0, nan]"));
    std::fs::write(&file, text).unwrap();
    let e = SynthConfig::load(Some(&file), &[]).unwrap_err().to_string();
    assert!(e.contains("subject.betas") && e.contains("nan.toml"), "{e}");
    // Not a list.
    let o = vec!["subject.betas=\"heavy\"".to_string()];
    let e = SynthConfig::load(Some(Path::new(TINY)), &o)
        .unwrap_err()
        .to_string();
    assert!(e.contains("betas"), "{e}");
    // A config built in code skips the load checks: the generator still refuses, no panic.
    let mut cfg = tiny_config(&[]);
    cfg.subject.betas = vec![0.0, f32::NAN];
    let e = shape_error(&cfg, "shape-nan-code");
    assert!(e.contains("subject.betas") && e.contains("finite"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn shaped_model_recentres_the_shape_space() {
    let model = body_model();
    let betas = [0.3f32, -0.5, 0.8, 0.1];
    let shaped = model.shaped(&betas).unwrap();
    let expected = shaped_rest(&model, &betas);
    for (v, p) in expected.iter().enumerate() {
        let r = shaped.v_template.row(v);
        assert!((DVec3::new(r[0] as f64, r[1] as f64, r[2] as f64) - *p).length() < 1e-6);
    }
    // The height direction makes the body taller, as it should.
    let height = |m: &BodyModel| {
        let y = m.v_template.column(1);
        y.iter().copied().fold(f32::NEG_INFINITY, f32::max)
            - y.iter().copied().fold(f32::INFINITY, f32::min)
    };
    let taller = model.shaped(&[0.0, 0.0, 0.0, 0.1]).unwrap();
    assert!(height(&taller) > height(&model) + 0.03);
    // Posing the shaped model with zero betas is posing the model with the betas.
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    let seq = pica::synth::motion::generate_with_betas(
        &model,
        &pica::synth::motion::MotionSpec::new(pica::synth::motion::MotionKind::Walk, 20),
        &betas,
    )
    .unwrap();
    assert_eq!(seq.betas(), &betas[..]);
    let p = seq.frame(15).unwrap();
    let mut zero = p.clone();
    zero.betas = vec![0.0; 4];
    let a = pica::body::posed_mesh(&model, &p, &device).unwrap();
    let b = pica::body::posed_mesh(&shaped, &zero, &device).unwrap();
    for (x, y) in a.positions.iter().zip(&b.positions) {
        assert!((*x - *y).length() < 1e-4, "{x} vs {y}");
    }
    // Zero (or no) betas give an exact copy; bad ones are errors.
    assert_eq!(model.shaped(&[]).unwrap().v_template, model.v_template);
    assert_eq!(
        model.shaped(&[0.0; 4]).unwrap().v_template,
        model.v_template
    );
    assert!(model.shaped(&[0.0; 5]).is_err());
    assert!(model.shaped(&[f32::NAN]).is_err());
}
