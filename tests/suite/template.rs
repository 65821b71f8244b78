//! The clothed template for loose garments (`pica::avatar::template`): marching tetrahedra on an
//! analytic field, the visual hull of an analytic sphere seen by calibrated cameras (every hull
//! vertex on the silhouette cones, computed here independently), smoothed skinning weights,
//! inverse LBS, limb contacts, and the whole chain on a tiny A-line-skirt capture (the cut is a
//! flared tube, not skin-tight), with bad inputs giving errors that name the problem.

use crate::common;

use glam::Vec3;
use ndarray::Array2;
use pica::avatar::template::{
    HullSettings, SilhouetteView, TemplateOptions, limb_contacts, reconstruct_template,
    unpose_points, visual_hull::visual_hull,
};
use pica::body::lbs::{BodyTensors, PoseBatch, lbs, tensor_points};
use pica::body::{BodyModel, BodySequence, nearest_skinning_weights, smoothed_skinning_weights};
use pica::capture::{Camera, Capture};
use pica::geometry::decimate::enclosed_volume;
use pica::geometry::{Mesh, ScalarGrid, extract_isosurface, icosphere, read_obj};
use pica::train::config::{ClothingSource, DataConfig, TrainConfig};
use pica::train::data::{avatar_init, body_model_path, fit_sequence, open_capture, select_frames};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pica-template-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

// ---------------------------------------------------------------- mesh checks

/// Every undirected edge in exactly two faces, once in each direction (closed, manifold,
/// consistently oriented); returns the Euler characteristic V − E + F.
fn assert_watertight(mesh: &Mesh) -> i64 {
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    for f in &mesh.faces {
        for k in 0..3 {
            *directed.entry((f[k], f[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    for (&(a, b), &n) in &directed {
        assert_eq!(n, 1, "directed edge ({a}, {b}) used {n} times");
        assert_eq!(
            directed.get(&(b, a)),
            Some(&1),
            "edge ({a}, {b}) has no opposite half-edge: open or inconsistently oriented"
        );
    }
    let edges = directed.len() as i64 / 2;
    let used: std::collections::HashSet<u32> = mesh.faces.iter().flatten().copied().collect();
    used.len() as i64 - edges + mesh.face_count() as i64
}

// ---------------------------------------------------------------- marching tetrahedra

#[test]
fn marching_tetrahedra_of_a_sphere_field_is_a_closed_sphere() {
    let (r, h) = (0.37f32, 0.05f32);
    let n = 21usize;
    let origin = Vec3::splat(-0.5);
    let mut values = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = origin + h * Vec3::new(i as f32, j as f32, k as f32);
                values.push(r - p.length());
            }
        }
    }
    let grid = ScalarGrid::new(origin, h, [n, n, n], values).unwrap();
    let mesh = extract_isosurface(&grid, 0.0).unwrap();
    assert_eq!(assert_watertight(&mesh), 2, "genus 0");
    // Linear interpolation of r − |x| along an edge of length ≤ √3 h errs by ≲ 3h²/(8r).
    for p in &mesh.positions {
        assert!((p.length() - r).abs() < 0.01, "{}", p.length());
    }
    let volume = enclosed_volume(&mesh);
    let sphere = 4.0 / 3.0 * std::f64::consts::PI * (r as f64).powi(3);
    assert!(volume > 0.0, "outward normals give a positive volume");
    assert!((volume / sphere - 1.0).abs() < 0.03, "{volume} vs {sphere}");
    // A field above the level on the border would leave the surface open: refused.
    let open = ScalarGrid::new(origin, h, [n, n, n], vec![1.0; n * n * n]).unwrap();
    let err = extract_isosurface(&open, 0.0).unwrap_err().to_string();
    assert!(err.contains("border"), "{err}");
    let empty = ScalarGrid::new(origin, h, [n, n, n], vec![-1.0; n * n * n]).unwrap();
    assert!(extract_isosurface(&empty, 0.0).is_err());
}

// ---------------------------------------------------------------- analytic sphere scene

const SPHERE_R: f32 = 0.3;
const SPHERE_C: Vec3 = Vec3::new(0.05, 1.0, -0.02);

/// Cameras on three rings (elevations −40°, 0°, 40°, six each, offset by 30° between rings) at
/// 1.6 m from the sphere's centre, 64×64, looking at it.
fn sphere_cameras() -> Vec<Camera> {
    let mut cams = Vec::new();
    for (ring, elev) in [-40.0f32, 0.0, 40.0].iter().enumerate() {
        for i in 0..6 {
            let az = (i as f32 * 60.0 + ring as f32 * 30.0).to_radians();
            let el = elev.to_radians();
            let eye =
                SPHERE_C + 1.6 * Vec3::new(el.cos() * az.cos(), el.sin(), el.cos() * az.sin());
            cams.push(Camera::look_at(eye, SPHERE_C, Vec3::Y, 0.6, 64, 64).unwrap());
        }
    }
    cams
}

/// The sphere's mask in `camera`: the fraction of 4×4 sub-pixel rays that pass within R of the
/// centre.
fn sphere_mask(camera: &Camera) -> Array2<f32> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let eye = camera.center();
    let to_world = camera.rotation.transpose();
    Array2::from_shape_fn((h, w), |(y, x)| {
        let mut hits = 0;
        for a in 0..4 {
            for b in 0..4 {
                let sx = x as f32 + (a as f32 + 0.5) / 4.0;
                let sy = y as f32 + (b as f32 + 0.5) / 4.0;
                let d = to_world
                    * Vec3::new(
                        (sx - camera.cx) / camera.fx,
                        (sy - camera.cy) / camera.fy,
                        1.0,
                    );
                let d = d.normalize();
                if (SPHERE_C - eye).cross(d).length() < SPHERE_R {
                    hits += 1;
                }
            }
        }
        hits as f32 / 16.0
    })
}

fn sphere_views() -> Vec<SilhouetteView> {
    sphere_cameras()
        .into_iter()
        .map(|camera| SilhouetteView {
            mask: sphere_mask(&camera),
            camera,
        })
        .collect()
}

fn hull_settings(voxel: f32) -> HullSettings {
    HullSettings {
        voxel_size: voxel,
        max_misses: 0,
        min_views: 4,
        smooth_iterations: 5,
        target_faces: 3000,
    }
}

/// Signed distance of `p` outside the silhouette cone of the sphere from `eye`:
/// `(angle(p − e, c − e) − asin(R / |c − e|)) · |p − e|` (positive outside).
fn cone_excess(p: Vec3, eye: Vec3) -> f32 {
    let (to_p, to_c) = (p - eye, SPHERE_C - eye);
    let angle = to_p.angle_between(to_c);
    let half = (SPHERE_R / to_c.length()).asin();
    (angle - half) * to_p.length()
}

#[test]
fn visual_hull_of_a_sphere_lies_on_the_silhouette_cones() {
    let views = sphere_views();
    let voxel = 0.02;
    let lo = SPHERE_C - Vec3::splat(0.45);
    let hi = SPHERE_C + Vec3::splat(0.45);
    let hull = visual_hull(
        &views,
        lo,
        hi,
        &hull_settings(voxel),
        &indicatif::ProgressBar::hidden(),
    )
    .unwrap();
    let mesh = &hull.mesh;
    assert!(!hull.touches_bounds);
    assert_eq!(assert_watertight(mesh), 2, "closed genus-0 surface");
    assert!(
        mesh.face_count() <= 3000 && mesh.face_count() > 1000,
        "{}",
        mesh.face_count()
    );
    let eyes: Vec<Vec3> = views.iter().map(|v| v.camera.center()).collect();
    let (mut worst_outside, mut worst_off, mut excess_sum) = (0.0f32, 0.0f32, 0.0f32);
    for &p in &mesh.positions {
        let excess: Vec<f32> = eyes.iter().map(|&e| cone_excess(p, e)).collect();
        // Inside every cone ...
        worst_outside = worst_outside.max(excess.iter().copied().fold(f32::MIN, f32::max));
        // ... and on the boundary of at least one.
        worst_off = worst_off.max(excess.iter().map(|x| x.abs()).fold(f32::MAX, f32::min));
        // The hull contains the sphere.
        assert!(
            (p - SPHERE_C).length() > SPHERE_R - voxel,
            "{p} inside the sphere"
        );
        excess_sum += (p - SPHERE_C).length() - SPHERE_R;
    }
    let mean_excess = excess_sum / mesh.vertex_count() as f32;
    eprintln!(
        "sphere hull: {} faces; worst outside a cone {worst_outside:.4} m, worst off every cone \
         {worst_off:.4} m, mean distance outside the sphere {mean_excess:.4} m",
        mesh.face_count()
    );
    // A pixel at the sphere is 1.6 m · 0.6 / 64 ≈ 1.5 cm; the masks resolve it to a fraction.
    assert!(worst_outside < voxel, "{worst_outside}");
    assert!(worst_off < voxel, "{worst_off}");
    // Eighteen cones around a sphere: the hull is a few millimetres out on average.
    assert!(mean_excess > 0.0 && mean_excess < 0.012, "{mean_excess}");
}

#[test]
fn a_view_that_disagrees_empties_the_hull_unless_it_may_miss() {
    let mut views = sphere_views();
    // The last camera's mask shows the sphere shifted 48 px to the side (its silhouette is
    // 40 px wide): its cone misses the others' intersection.
    let shifted = {
        let m = &views[17].mask;
        let mut out = Array2::zeros(m.dim());
        for ((y, x), v) in m.indexed_iter() {
            if x >= 48 {
                out[[y, x - 48]] = *v;
            }
        }
        out
    };
    views[17].mask = shifted;
    let lo = SPHERE_C - Vec3::splat(0.45);
    let hi = SPHERE_C + Vec3::splat(0.45);
    let progress = indicatif::ProgressBar::hidden();
    let err = visual_hull(&views, lo, hi, &hull_settings(0.03), &progress)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("empty") && err.contains("calibration"),
        "{err}"
    );
    let tolerant = HullSettings {
        max_misses: 1,
        ..hull_settings(0.03)
    };
    let hull = visual_hull(&views, lo, hi, &tolerant, &progress).unwrap();
    assert_eq!(assert_watertight(&hull.mesh), 2);
    // Too few views for min_views.
    let err = visual_hull(&views[..3], lo, hi, &hull_settings(0.03), &progress)
        .unwrap_err()
        .to_string();
    assert!(err.contains("min_views"), "{err}");
}

// ---------------------------------------------------------------- skinning weights, inverse LBS

/// Two unit-weight "legs" (icospheres at x = ±0.1), joint 0 on the left, joint 1 on the right.
fn two_legs() -> (Mesh, Array2<f32>) {
    let a = icosphere(2, 0.05);
    let n = a.vertex_count();
    let mut positions: Vec<Vec3> = a.positions.iter().map(|p| *p - 0.1 * Vec3::X).collect();
    positions.extend(a.positions.iter().map(|p| *p + 0.1 * Vec3::X));
    let mut faces = a.faces.clone();
    faces.extend(a.faces.iter().map(|f| f.map(|v| v + n as u32)));
    let weights = Array2::from_shape_fn((2 * n, 2), |(v, j)| ((v < n) == (j == 0)) as u8 as f32);
    (Mesh::new(positions, faces).unwrap(), weights)
}

#[test]
fn smoothed_weights_blend_the_legs_where_nearest_weights_split() {
    let (body, weights) = two_legs();
    // A row of points across the gap, 5 cm in front of the legs (a skirt's front).
    let points: Vec<Vec3> = (-4..=4)
        .map(|i| Vec3::new(i as f32 * 0.025, 0.0, 0.1))
        .collect();
    let nearest = nearest_skinning_weights(&body, &weights, &points).unwrap();
    let smooth = smoothed_skinning_weights(&body, &weights, &points, 0.05).unwrap();
    for i in 0..points.len() {
        assert!((smooth.row(i).sum() - 1.0).abs() < 1e-5);
        assert!(nearest[[i, 0]] == 0.0 || nearest[[i, 0]] == 1.0);
    }
    // The middle point gets half of each by symmetry; the weights move monotonically across.
    assert!((smooth[[4, 0]] - 0.5).abs() < 1e-3, "{}", smooth[[4, 0]]);
    for i in 1..points.len() {
        assert!(smooth[[i, 0]] < smooth[[i - 1, 0]]);
    }
    // Points just left of the middle: nearest says "left leg only", smoothed blends.
    assert_eq!(nearest[[3, 0]], 1.0);
    assert!(
        smooth[[3, 0]] > 0.5 && smooth[[3, 0]] < 0.95,
        "{}",
        smooth[[3, 0]]
    );
    // σ → 0 recovers the nearest vertex.
    let sharp = smoothed_skinning_weights(&body, &weights, &points, 1e-4).unwrap();
    for i in [0, 2, 6, 8] {
        assert!((sharp[[i, 0]] - nearest[[i, 0]]).abs() < 1e-3);
    }
    // A weight table that does not match the body is an error.
    let err = smoothed_skinning_weights(&body, &Array2::zeros((3, 2)), &points, 0.05)
        .unwrap_err()
        .to_string();
    assert!(err.contains("one weight row per body vertex"), "{err}");
}

// ---------------------------------------------------------------- the tiny A-line capture

/// The tiny synthetic capture (`configs/synth-tiny.toml`) in an A-line skirt
/// (`garment.flare = 0.18`, `garment.hem = 1.1`), generated once per test binary.
fn capture_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tmp("capture");
        let root = common::root();
        std::env::set_current_dir(&root).unwrap();
        let cfg = pica::synth::capture::SynthConfig::load(
            Some(&root.join("configs/synth-tiny.toml")),
            &[
                "garment.flare=0.18".to_string(),
                "garment.hem=1.1".to_string(),
            ],
        )
        .unwrap();
        pica::synth::capture::generate(&cfg, &dir, false).unwrap();
        dir
    })
}

fn inputs(dir: &Path, train_views: usize) -> (Capture, BodyModel, BodySequence) {
    let data = DataConfig {
        train_views,
        ..DataConfig::default()
    };
    let capture = open_capture(dir, &data).unwrap();
    let body = BodyModel::load_npz(body_model_path(&capture, &data)).unwrap();
    let poses = fit_sequence(
        &select_frames(capture.body().unwrap(), capture.frames()).unwrap(),
        &body,
    )
    .unwrap();
    (capture, body, poses)
}

/// Options sized for the 64×64 capture: 2 cm voxels.
fn tiny_options() -> TemplateOptions {
    TemplateOptions {
        voxel_size: 0.02,
        target_faces: 2000,
        ..TemplateOptions::default()
    }
}

#[test]
fn inverse_lbs_returns_the_body_to_its_rest_shape() {
    let (_, body, poses) = inputs(capture_dir(), 0);
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    let tensors = BodyTensors::new(&body, &device);
    let t = poses.frame_count() - 1;
    let out = lbs(
        &tensors,
        &PoseBatch::from_params(&[poses.frame(t).unwrap()], &tensors).unwrap(),
    )
    .unwrap();
    let posed = tensor_points(&out.vertices, 0).unwrap();
    let rest = tensor_points(&out.v_posed, 0).unwrap();
    let back = unpose_points(&posed, &body.weights, &out, 0).unwrap();
    let moved = posed
        .iter()
        .zip(&rest)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    let err = back
        .iter()
        .zip(&rest)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(moved > 0.05, "the last frame is posed ({moved} m)");
    assert!(err < 1e-4, "inverse LBS error {err} m");
    let bad = unpose_points(&posed[..10], &body.weights, &out, 0).unwrap_err();
    assert!(bad.to_string().contains("weights"), "{bad}");
}

#[test]
fn limb_contacts_find_surfaces_the_pose_brought_together() {
    let (_, body, poses) = inputs(capture_dir(), 0);
    let rest = body.template_mesh();
    let names = &body.joint_names;
    // The frame-0 body (the rest pose, translated) touches nothing the rest pose does not.
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    let frame0 = pica::body::posed_mesh(&body, &poses.frame(0).unwrap(), &device).unwrap();
    let none = limb_contacts(&frame0, &rest, &body.weights, names, 0.02, 0.1).unwrap();
    assert!(none.is_empty(), "{none:?}");
    // Move a hand vertex 1 mm beside the nearest leg vertex that is over 15 cm from it at rest:
    // a contact between a hand joint and a leg joint.
    let dominant = |v: usize| {
        let row = body.weights.row(v);
        (0..row.len())
            .max_by(|&a, &b| row[a].total_cmp(&row[b]))
            .unwrap()
    };
    let hand = (0..rest.vertex_count())
        .find(|&v| names[dominant(v)].to_lowercase().contains("hand"))
        .expect("a hand vertex");
    let hip = (0..rest.vertex_count())
        .filter(|&v| {
            let n = names[dominant(v)].to_lowercase();
            (n.contains("leg") || n.contains("thigh"))
                && rest.positions[v].distance(rest.positions[hand]) > 0.15
        })
        .min_by(|&a, &b| {
            rest.positions[a]
                .distance(rest.positions[hand])
                .total_cmp(&rest.positions[b].distance(rest.positions[hand]))
        })
        .expect("a leg vertex");
    let mut posed = rest.positions.clone();
    posed[hand] = rest.positions[hip] + Vec3::new(0.001, 0.0, 0.0);
    let posed = rest.with_positions(posed).unwrap();
    let found = limb_contacts(&posed, &rest, &body.weights, names, 0.02, 0.1).unwrap();
    assert!(!found.is_empty());
    let c = &found[0];
    assert!(c.min_distance <= 0.0011, "{c:?}");
    assert!(
        c.joints.contains(&names[dominant(hand)]) && c.joints.contains(&names[dominant(hip)]),
        "{c:?}"
    );
}

/// Radial distance from the vertical axis through `axis` (x, z).
fn radial(p: Vec3, axis: glam::Vec2) -> f32 {
    (glam::Vec2::new(p.x, p.z) - axis).length()
}

#[test]
fn the_template_cut_of_an_a_line_skirt_is_a_flared_tube() {
    let (capture, body, poses) = inputs(capture_dir(), 0);
    let template = reconstruct_template(&body, &poses, &capture, &tiny_options()).unwrap();
    let r = &template.report;
    eprintln!("{}", serde_json::to_string_pretty(r).unwrap());
    assert_eq!(r.frame, 0);
    assert_eq!(r.views.len(), 6);
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    // Measured 0.934 on this 6-view 64-px capture: body vertices on the silhouette rim fall
    // within a voxel of the hull's surface, on either side.
    assert!(r.body_inside_hull > 0.9, "{}", r.body_inside_hull);
    assert_eq!(
        assert_watertight(&template.posed),
        assert_watertight(&template.canonical)
    );
    assert!(
        // Decimation targets V = F/2 + 2 vertices, exact for genus 0; this hull measured genus 8
        // (1002 vertices, 2032 faces: arms near the hips close loops), hence the slack.
        template.posed.face_count() <= 2100,
        "{} faces",
        template.posed.face_count()
    );
    // The canonical template poses back to the posed one with its weights (frame 0 is the rest
    // pose with the capture's translation, so canonical = posed − translation up to the LBS).
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    let tensors = BodyTensors::new(&body, &device);
    let out = lbs(
        &tensors,
        &PoseBatch::from_params(&[poses.frame(0).unwrap()], &tensors).unwrap(),
    )
    .unwrap();
    let again = unpose_points(&template.posed.positions, &template.weights, &out, 0).unwrap();
    for (a, b) in again.iter().zip(&template.canonical.positions) {
        assert!(a.distance(*b) < 1e-5);
    }
    // The cut, in canonical space, against the body's rest shape.
    let clothing = &template.clothing.mesh;
    let rest = body.template_mesh();
    let garment = read_obj(&capture_dir().join("ground_truth/garment_rest.obj"))
        .unwrap()
        .mesh;
    let (glo, ghi) = garment.bounds().unwrap();
    let (clo, chi) = clothing.bounds().unwrap();
    eprintln!(
        "cut heights {:.3}..{:.3}, garment {:.3}..{:.3}",
        clo.y, chi.y, glo.y, ghi.y
    );
    assert!(
        (clo.y - glo.y).abs() < 0.08,
        "hem at {} vs {}",
        clo.y,
        glo.y
    );
    assert!(
        (chi.y - ghi.y).abs() < 0.1,
        "waist at {} vs {}",
        chi.y,
        ghi.y
    );
    let axis = glam::Vec2::new((glo.x + ghi.x) / 2.0, (glo.z + ghi.z) / 2.0);
    let band = |y: f32, m: &Mesh| -> Vec<f32> {
        m.positions
            .iter()
            .filter(|p| (p.y - y).abs() < 0.04)
            .map(|&p| radial(p, axis))
            .collect()
    };
    let hem_y = clo.y + 0.04;
    let cut_hem = band(hem_y, clothing).into_iter().fold(0.0f32, f32::max);
    let body_hem = band(hem_y, &rest).into_iter().fold(0.0f32, f32::max);
    let true_hem = band(hem_y, &garment).into_iter().fold(0.0f32, f32::max);
    eprintln!(
        "radius at the hem: cut {cut_hem:.3} m, body {body_hem:.3} m, garment {true_hem:.3} m"
    );
    assert!(
        cut_hem > body_hem + 0.05,
        "cut {cut_hem} vs body {body_hem}"
    );
    assert!(
        (cut_hem - true_hem).abs() < 0.05,
        "cut {cut_hem} vs garment {true_hem}"
    );
    // Flared: wider at the hem than at the waist.
    let cut_waist = band(chi.y - 0.04, clothing)
        .into_iter()
        .fold(0.0f32, f32::max);
    assert!(
        cut_hem > cut_waist + 0.05,
        "hem {cut_hem} vs waist {cut_waist}"
    );
    // No head, arms or hands in the cut.
    assert!(chi.y < ghi.y + 0.1);
    // Against the ground truth, as `--compare-ground-truth` reports it.
    let gt = pica::avatar::template::compare_with_ground_truth(&capture, &template).unwrap();
    eprintln!("{}", serde_json::to_string_pretty(&gt).unwrap());
    // Measured on this 6-view 64-px capture with 2 cm voxels: template → truth 3.1 cm (the hull
    // closes the space under the skirt), visible truth → template 1.5 cm, cut ↔ rest garment
    // 2.1 / 1.6 cm. The 1 cm targets of issue #18 are for demo-resolution captures.
    assert!(gt.template_to_truth_mean < 0.04, "{gt:?}");
    assert!(gt.visible_truth_to_template_mean < 0.03, "{gt:?}");
    assert!(gt.clothing_vs_garment_rest.a_to_b_mean < 0.03, "{gt:?}");
    assert!(gt.clothing_vs_garment_rest.b_to_a_mean < 0.03, "{gt:?}");
    // The seen part of the garment is most of it, and close to the cut.
    assert!(
        gt.seen_garment_fraction > 0.3 && gt.seen_garment_fraction <= 1.0,
        "{gt:?}"
    );
    assert!(gt.seen_garment_to_posed_clothing_mean < 0.03, "{gt:?}");
}

#[test]
fn training_can_take_the_clothing_from_the_template() {
    let cfg: TrainConfig = pica::config::load_config(
        &common::root().join("configs/test.toml"),
        &[
            "data.clothing=\"template\"".to_string(),
            "data.template.voxel_size=0.02".to_string(),
            "data.template.target_faces=1500".to_string(),
            "data.train_views=5".to_string(),
        ],
    )
    .unwrap();
    assert_eq!(cfg.data.clothing, ClothingSource::Template);
    let capture = open_capture(capture_dir(), &cfg.data).unwrap();
    let init = avatar_init(&capture, &cfg.data).unwrap();
    let clothing = init.clothing.unwrap();
    assert!(
        clothing.face_count() > 100 && clothing.face_count() < 1500,
        "{}",
        clothing.face_count()
    );
    // Bad keys name themselves.
    for (set, key) in [
        ("data.template.voxel_size=0", "data.template.voxel_size"),
        ("data.template.cut.frames=[1]", "data.template.cut.frames"),
        ("data.template.min_views=1", "data.template.min_views"),
    ] {
        let err = pica::config::load_config::<TrainConfig>(
            &common::root().join("configs/test.toml"),
            &["data.template.max_misses=1".to_string(), set.to_string()],
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains(key), "{set}: {err}");
    }
}

#[test]
fn bad_captures_give_clear_errors() {
    // Too few views for the frame.
    let (capture, body, poses) = inputs(capture_dir(), 3);
    let err = reconstruct_template(&body, &poses, &capture, &tiny_options())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("3 training views") && err.contains("min_views"),
        "{err}"
    );
    // A frame outside the capture.
    let (capture, body, poses) = inputs(capture_dir(), 0);
    let err = reconstruct_template(
        &body,
        &poses,
        &capture,
        &TemplateOptions {
            frame: Some(999),
            ..tiny_options()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("data.template.frame") && err.contains("999"),
        "{err}"
    );
    // Masks that disagree with the calibration: every camera moved 2 m sideways, so the
    // silhouette cones meet 2 m from the body.
    let copy = tmp("moved-cameras");
    common::copy_dir(capture_dir(), &copy);
    let csv = std::fs::read_to_string(copy.join("calibration.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    let tx = header.split(',').position(|c| c == "tx").unwrap();
    let mut moved = format!("{header}\n");
    for line in lines {
        let mut cols: Vec<String> = line.split(',').map(str::to_string).collect();
        cols[tx] = format!("{}", cols[tx].parse::<f64>().unwrap() + 2.0);
        moved += &(cols.join(",") + "\n");
    }
    std::fs::write(copy.join("calibration.csv"), moved).unwrap();
    let (capture, body, poses) = inputs(&copy, 0);
    let err = reconstruct_template(&body, &poses, &capture, &tiny_options())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("empty") && err.contains("calibration.csv"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&copy);
}

#[test]
fn cli_writes_the_template_the_cut_and_the_report() {
    let out = tmp("cli");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(["avatar", "template", "--capture"])
        .arg(capture_dir())
        .arg("--out")
        .arg(&out)
        .args([
            "--frame",
            "0",
            "--compare-ground-truth",
            "--set",
            "data.template.voxel_size=0.02",
            "--set",
            "data.template.target_faces=2000",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("ground truth (frame 0)"), "{stdout}");
    let template = read_obj(&out.join("template.obj")).unwrap().mesh;
    let posed = read_obj(&out.join("template_posed.obj")).unwrap().mesh;
    let clothing = read_obj(&out.join("clothing.obj")).unwrap().mesh;
    assert_eq!(template.faces, posed.faces);
    assert!(clothing.face_count() < template.face_count());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["frame"], 0);
    assert_eq!(report["voxel_size"], 0.02);
    assert_eq!(report["views"].as_array().unwrap().len(), 6);
    assert_eq!(report["template_faces"], template.face_count());
    assert_eq!(report["clothing_faces"], clothing.face_count());
    assert!(report["timings"]["total"].as_f64().unwrap() > 0.0);
    assert!(
        report["ground_truth"]["clothing_vs_garment_rest"]["a_to_b_mean"]
            .as_f64()
            .unwrap()
            < 0.05
    );
    assert!(out.join("config.resolved.toml").is_file());
    let _ = std::fs::remove_dir_all(&out);
}
