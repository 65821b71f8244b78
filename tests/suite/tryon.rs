//! Virtual try-on (`pica::tryon`, `pica tryon`; issue #16): the garment transfer is exact for a
//! rigid motion of the body and keeps the garment's distance from a grown body; the collision
//! resolve empties the body and leaves an outside garment alone; the tried-on avatar's body is
//! the wearer's and its garment is the other avatar's, coloured by that avatar's colour MLP; the
//! CLI writes its outputs and refuses runs it cannot combine.
#![allow(deprecated)] // Device::ndarray

use burn::tensor::{Device, Tensor};
use glam::{Mat3, Quat, Vec3};
use ndarray::{Array2, Array3};
use pica::animate::{ClothDrive, animate};
use pica::avatar::{Avatar, AvatarConfig, AvatarInit};
use pica::body::{BodyModel, BodyParams, BodySequence};
use pica::capture::Camera;
use pica::geometry::{Mesh, TriangleBvh, icosphere, vertex_vertex_adjacency};
use pica::tryon::{
    TryOnConfig, VIEW_ELEVATIONS_DEG, covered_faces, dilate_faces, dress, inside_fraction,
    nearest_source_faces, resolve_collisions, seen_fractions, transfer, view_directions,
};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

// ---------------------------------------------------------------- fixtures

fn device() -> Device {
    Device::ndarray()
}

fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().to_vec::<f32>().expect("f32 tensor")
}

/// A three-joint icosphere body of radius 0.3 whose one shape direction grows it radially by
/// 10 % per unit β (so β = 1.5 is a body 15 % wider), weights blending upper and lower halves.
fn sphere_body(subdivisions: usize) -> BodyModel {
    let mesh = icosphere(subdivisions, 0.3);
    let v = mesh.vertex_count();
    let mut v_template = Array2::zeros((v, 3));
    let mut weights = Array2::zeros((v, 3));
    let mut shapedirs = Array3::zeros((v, 3, 1));
    let mut j_regressor = Array2::zeros((3, v));
    let (mut up, mut down) = (0usize, 0usize);
    for (i, p) in mesh.positions.iter().enumerate() {
        for c in 0..3 {
            v_template[[i, c]] = p[c];
            shapedirs[[i, c, 0]] = 0.1 * p[c];
        }
        let t = ((p.y + 0.2) / 0.4).clamp(0.0, 1.0);
        let s = t * t * (3.0 - 2.0 * t);
        weights[[i, 0]] = 0.2;
        weights[[i, 1]] = 0.8 * s;
        weights[[i, 2]] = 0.8 * (1.0 - s);
        up += usize::from(p.y > 0.15);
        down += usize::from(p.y < -0.15);
    }
    for (i, p) in mesh.positions.iter().enumerate() {
        j_regressor[[0, i]] = 1.0 / v as f32;
        if p.y > 0.15 {
            j_regressor[[1, i]] = 1.0 / up as f32;
        }
        if p.y < -0.15 {
            j_regressor[[2, i]] = 1.0 / down as f32;
        }
    }
    let model = BodyModel {
        v_template,
        faces: mesh.faces.clone(),
        shapedirs,
        exprdirs: Array3::zeros((v, 3, 0)),
        posedirs: None,
        j_regressor,
        weights,
        parents: vec![-1, 0, 0],
        joint_names: vec!["root".into(), "upper".into(), "lower".into()],
    };
    model.validate(Path::new("test body")).expect("valid body");
    model
}

/// The faces of an icosphere of `radius` whose centroid height is in `band`: a tube.
fn band(radius: f32, band: std::ops::Range<f32>) -> Mesh {
    let sphere = icosphere(2, radius);
    let mut map = vec![u32::MAX; sphere.vertex_count()];
    let mut positions = Vec::new();
    let faces = sphere
        .faces
        .iter()
        .filter(|f| {
            band.contains(
                &(f.iter()
                    .map(|&v| sphere.positions[v as usize].y)
                    .sum::<f32>()
                    / 3.0),
            )
        })
        .map(|f| {
            f.map(|v| {
                if map[v as usize] == u32::MAX {
                    map[v as usize] = positions.len() as u32;
                    positions.push(sphere.positions[v as usize]);
                }
                map[v as usize]
            })
        })
        .collect();
    Mesh::new(positions, faces).expect("band")
}

/// Three training frames of mild poses with shape `beta`.
fn poses(beta: f32) -> BodySequence {
    let p: [[[f32; 3]; 3]; 3] = [
        [[0.0; 3], [0.1, 0.0, 0.0], [0.0, 0.0, 0.1]],
        [[0.0, 0.1, 0.0], [0.0, 0.0, 0.15], [0.1, 0.0, 0.0]],
        [[0.0; 3], [0.0, 0.1, 0.0], [-0.1, 0.0, 0.0]],
    ];
    BodySequence::new(
        "poses.npz",
        None,
        vec![beta],
        Array2::from_shape_fn((3, 3), |(i, c)| p[i][0][c]),
        Array3::from_shape_fn((3, 2, 3), |(i, j, c)| p[i][j + 1][c]),
        Array2::zeros((3, 0)),
        Array2::zeros((3, 3)),
    )
    .expect("sequence")
}

fn config(seed: u64) -> AvatarConfig {
    AvatarConfig {
        points_per_face: 2,
        feature_dims: 8,
        color_hidden: 16,
        color_layers: 1,
        pose_code_dims: 2,
        latent_dims: 4,
        deform_hidden: 16,
        deform_layers: 1,
        deform_frequencies: 2,
        init_seed: seed,
        ..AvatarConfig::default()
    }
}

fn avatar(body: &BodyModel, beta: f32, clothing: Option<Mesh>, seed: u64) -> Avatar {
    let init = AvatarInit {
        body: body.clone(),
        poses: poses(beta),
        clothing,
    };
    Avatar::new(&init, &config(seed), &device()).expect("avatar")
}

fn front() -> Camera {
    Camera::look_at(Vec3::new(0.0, 0.05, 1.4), Vec3::ZERO, Vec3::Y, 0.8, 40, 40).expect("camera")
}

/// Unsigned distance of each point to `mesh`.
fn distances(points: &[Vec3], mesh: &Mesh) -> Vec<f32> {
    let bvh = TriangleBvh::new(mesh).unwrap();
    bvh.closest_points(points)
        .unwrap()
        .iter()
        .map(|c| c.distance)
        .collect()
}

// ---------------------------------------------------------------- transfer and resolve

#[test]
fn transfer_follows_a_rigid_motion_of_the_body_exactly() {
    let body = icosphere(2, 0.3);
    let garment = band(0.34, -0.2..0.05);
    let r = Mat3::from_quat(Quat::from_euler(glam::EulerRot::XYZ, 0.4, -1.1, 0.25));
    let t = Vec3::new(0.5, -0.2, 1.3);
    let moved = body
        .with_positions(body.positions.iter().map(|p| r * *p + t).collect())
        .unwrap();
    let got = transfer(&garment, &body, &moved).unwrap();
    for (g, x) in got.iter().zip(&garment.positions) {
        let want = r * *x + t;
        assert!((*g - want).length() < 2e-5, "{g} vs {want}");
    }
}

#[test]
fn transfer_keeps_the_garment_at_its_distance_from_a_grown_body() {
    let body = icosphere(3, 0.3);
    let grown = body
        .with_positions(body.positions.iter().map(|p| 1.2 * *p).collect())
        .unwrap();
    let garment = band(0.34, -0.2..0.05);
    let before = distances(&garment.positions, &body);
    let got = transfer(&garment, &body, &grown).unwrap();
    let after = distances(&got, &grown);
    for (i, (a, b)) in after.iter().zip(&before).enumerate() {
        assert!(
            (a - b).abs() < 1.5e-3,
            "vertex {i}: {a} m from the grown body, {b} before"
        );
    }
    // Scaling the garment with the body would have put it 4.8 cm out, not 4 cm.
    let mean: f32 = got.iter().map(|p| p.length()).sum::<f32>() / got.len() as f32;
    assert!((mean - 0.40).abs() < 4e-3, "mean radius {mean}");
    // Different topologies are refused.
    let other = icosphere(2, 0.3);
    let e = transfer(&garment, &body, &other).unwrap_err().to_string();
    assert!(e.contains("topology"), "{e}");
}

#[test]
fn the_resolve_empties_the_body_and_leaves_an_outside_garment_alone() {
    let body = icosphere(3, 0.3);
    let inner = band(0.285, -0.2..0.05);
    let adjacency = vertex_vertex_adjacency(&inner);
    assert_eq!(inside_fraction(&inner.positions, &body).unwrap(), 1.0);
    let margin = 0.004;
    let (out, iterations) =
        resolve_collisions(&inner.positions, &adjacency, &body, margin, 100).unwrap();
    assert!(
        iterations > 0 && iterations < 100,
        "{iterations} iterations"
    );
    assert_eq!(inside_fraction(&out, &body).unwrap(), 0.0);
    for (i, d) in distances(&out, &body).iter().enumerate() {
        assert!(
            (0.5 * margin - 1e-4..=3.0 * margin).contains(d),
            "vertex {i}: {d} m from the body"
        );
    }
    let outer = band(0.34, -0.2..0.05);
    let (same, iterations) = resolve_collisions(
        &outer.positions,
        &vertex_vertex_adjacency(&outer),
        &body,
        margin,
        100,
    )
    .unwrap();
    assert_eq!(iterations, 0);
    assert_eq!(same, outer.positions);
}

// ---------------------------------------------------------------- the dressed avatar

#[test]
fn the_dressed_avatar_has_the_wearers_body_and_the_garments_colours() {
    let body = sphere_body(2);
    let garment = band(0.34, -0.2..0.05);
    // Same shape: the fit is the identity, so every Gaussian can be compared exactly.
    // The wearer wears the same mesh with other parameters (another seed), so its own garment
    // shows what the wearer's colour MLP and features would give.
    let wearer = avatar(&body, 0.5, Some(garment.clone()), 1);
    let source = avatar(&body, 0.5, Some(garment.clone()), 2);
    // No inpainting here: the wearer's body stays exactly its own (the next test covers it).
    let plain = TryOnConfig {
        inpaint: false,
        ..TryOnConfig::default()
    };
    let tried = dress(&wearer, &body, &source, &plain).unwrap();
    assert!(tried.avatar.is_try_on());
    assert_eq!(tried.report.inside_after_resolve, 0.0);
    assert_eq!(tried.report.resolve_iterations, 0);
    assert!(tried.report.transfer_max < 1e-5, "{:?}", tried.report);
    let pose = BodyParams::rest(3);
    let camera = front();
    let g = tried.avatar.pose_gaussians(&pose, None, &camera).unwrap();
    let a = wearer.pose_gaussians(&pose, None, &camera).unwrap();
    let b = source.pose_gaussians(&pose, None, &camera).unwrap();
    let nb = wearer.body.gaussian_count();
    let nc = source.clothing.as_ref().unwrap().gaussian_count();
    assert_eq!(tried.avatar.gaussian_count(), nb + nc);
    let rows = |t: Tensor<2>, from: usize, n: usize| host(t.narrow(0, from, n));
    let close = |x: &[f32], y: &[f32], tol: f32, what: &str| {
        assert_eq!(x.len(), y.len());
        let worst = x
            .iter()
            .zip(y)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f32::max);
        assert!(worst <= tol, "{what}: max difference {worst}");
        worst
    };
    // Body: the wearer's, colours from the wearer's MLP.
    close(
        &rows(g.means.clone(), 0, nb),
        &rows(a.means.clone(), 0, nb),
        1e-6,
        "body means",
    );
    close(
        &rows(g.features.clone(), 0, nb),
        &rows(a.features.clone(), 0, nb),
        1e-6,
        "body colours",
    );
    // Garment: the source's Gaussians, coloured by the source's MLP ...
    let skip = source.body.gaussian_count();
    close(
        &rows(g.means.clone(), nb, nc),
        &rows(b.means.clone(), skip, nc),
        2e-5,
        "garment means",
    );
    close(
        &rows(g.features.clone(), nb, nc),
        &rows(b.features.clone(), skip, nc),
        1e-4,
        "garment colours",
    );
    // ... which differ from the wearer's own garment colours: the match above has teeth.
    let own = rows(a.features.clone(), nb, nc);
    let gar = rows(g.features.clone(), nb, nc);
    let worst = own
        .iter()
        .zip(&gar)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f32::max);
    assert!(
        worst > 1e-2,
        "the wearer's own garment colours equal the source's ({worst})"
    );
    // It renders, with the garment's label where the garment is.
    let r = tried.avatar.render_pose(&pose, &camera, [0.0; 3]).unwrap();
    let label = host(r.label);
    assert!(
        label.iter().any(|&l| l > 0.5),
        "no clothing label in the render"
    );
}

#[test]
fn a_garment_moves_onto_a_wider_wearer_and_stays_outside_in_motion() {
    let body = sphere_body(2);
    // A tight top on a slim body, worn by a body 15 % wider (β = 1.5).
    let source = avatar(&body, 0.0, Some(band(0.31, -0.2..0.1)), 2);
    let wearer = avatar(&body, 1.5, None, 1);
    let rest_garment = source.rest_meshes().unwrap().clothing.unwrap();
    let wide_body = wearer.rest_meshes().unwrap().body;
    // Unfitted, the top would be inside the wider body.
    assert!(inside_fraction(&rest_garment.positions, &wide_body).unwrap() > 0.9);
    let tried = dress(&wearer, &body, &source, &TryOnConfig::default()).unwrap();
    assert!(
        tried.report.inside_after_resolve <= 0.01,
        "{:?}",
        tried.report
    );
    // The fitted top keeps its clearance over the wider body (about 1 cm, as on the slim one).
    let slim = source.rest_meshes().unwrap().body;
    let before = distances(&rest_garment.positions, &slim);
    let after = distances(&tried.garment.positions, &wide_body);
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    assert!(
        (mean(&after) - mean(&before)).abs() < 3e-3,
        "clearance {} m on the wearer, {} m on the source ({:?})",
        mean(&after),
        mean(&before),
        tried.report
    );
    // Posed through a motion by LBS with the wearer's weights: outside in every frame.
    let motion: Vec<BodyParams> = poses(0.0).frames();
    let anim = animate(&tried.avatar, &motion, &ClothDrive::lbs(), |_, _| {}).unwrap();
    let faces: Vec<[u32; 3]> = anim
        .body_faces
        .iter()
        .map(|f| f.map(|v| v as u32))
        .collect();
    for (t, f) in anim.frames.iter().enumerate() {
        let posed = Mesh::new(f.body.clone(), faces.clone()).unwrap();
        let inside = inside_fraction(f.clothing.as_ref().unwrap(), &posed).unwrap();
        assert!(inside <= 0.01, "frame {t}: {:.1}% inside", 100.0 * inside);
    }
}

#[test]
fn the_body_under_the_wearers_own_garment_takes_the_look_of_visible_body() {
    let body = sphere_body(2);
    // The wearer's own garment: a zone of a larger sphere over the middle of the body.
    let mut wearer = avatar(&body, 0.0, Some(band(0.36, -0.1..0.2)), 1);
    let rest = wearer.rest_meshes().unwrap();
    let own = rest.clothing.as_ref().unwrap();
    // Horizontal views only: a ray keeps its height, so it meets the zone exactly when it
    // starts within the zone's heights (−0.1..0.2, jagged by up to half a triangle: ±0.06);
    // the convex body hides nothing from itself.
    let horizontal = view_directions(16, &[0.0]);
    let covered = covered_faces(&rest.body, own, &horizontal, 0.3, 0.25).unwrap();
    let centre_y = |f: usize| rest.body.triangle(f).iter().map(|p| p.y).sum::<f32>() / 3.0;
    for (f, &hidden) in covered.iter().enumerate() {
        let y = centre_y(f);
        if (-0.1 + 0.06..0.2 - 0.06).contains(&y) {
            assert!(hidden, "face {f} at y = {y} should be hidden");
        }
        // (The poles face no horizontal view: not seen bare either, so not the garment's doing.)
        if !(-0.1 - 0.06..=0.2 + 0.06).contains(&y) {
            assert!(!hidden, "face {f} at y = {y} should be visible");
        }
    }
    assert!(covered.iter().filter(|&&c| c).count() > 20);
    // Oblique views see past the zone's edges: fewer faces are hidden.
    let rig = view_directions(24, &VIEW_ELEVATIONS_DEG);
    let covered_rig = covered_faces(&rest.body, own, &rig, 0.3, 0.25).unwrap();
    let (n_h, n_r) = (
        covered.iter().filter(|&&c| c).count(),
        covered_rig.iter().filter(|&&c| c).count(),
    );
    assert!(
        n_r > 0 && n_r < n_h,
        "{n_r} hidden by the rig, {n_h} horizontally"
    );

    // Mark every body Gaussian with its face index (features and normal offsets); the dressed
    // avatar's repainted faces carry their source faces' marks, the others their own.
    let k = wearer.body.per_face();
    let dims = wearer.body.feature_dims();
    let n = wearer.body.gaussian_count();
    let marks: Vec<f32> = (0..n).flat_map(|i| vec![(i / k) as f32; dims]).collect();
    wearer.body.features = burn::module::Param::from_tensor(Tensor::from_data(
        burn::tensor::TensorData::new(marks, [n, dims]),
        &device(),
    ));
    let offset_marks: Vec<f32> = (0..n).map(|i| 1e-6 * (i / k) as f32).collect();
    wearer.body.offsets = burn::module::Param::from_tensor(Tensor::from_data(
        burn::tensor::TensorData::new(offset_marks, [n, 1]),
        &device(),
    ));
    let source_avatar = avatar(&body, 0.0, Some(band(0.34, -0.3..-0.1)), 2);
    let config = TryOnConfig::default();
    let tried = dress(&wearer, &body, &source_avatar, &config).unwrap();
    // The documented composition: hidden by the rig, grown by the rings, sources well seen.
    let rest = wearer.rest_meshes().unwrap();
    let own = rest.clothing.as_ref().unwrap();
    let hidden = covered_faces(&rest.body, own, &rig, config.reach, config.min_seen).unwrap();
    let targets = dilate_faces(&rest.body, &hidden, config.inpaint_rings);
    let with = seen_fractions(&rest.body, own, &rig, config.reach)
        .unwrap()
        .with_garment;
    let sources: Vec<bool> = (0..targets.len())
        .map(|f| !targets[f] && with[f] >= config.min_seen)
        .collect();
    let source = nearest_source_faces(&rest.body, &targets, &sources);
    let repainted = targets.iter().filter(|&&t| t).count();
    assert!(repainted > n_r, "the rings add faces: {repainted} vs {n_r}");
    assert_eq!(tried.report.inpainted_body_faces, repainted);
    for (f, &s) in source.iter().enumerate() {
        if targets[f] {
            assert!(sources[s], "face {f} copies face {s}, not a source");
        } else {
            assert_eq!(s, f);
        }
    }
    let got = host(tried.avatar.body.features.val());
    let got_offsets = host(tried.avatar.body.offsets.val());
    for (f, &s) in source.iter().enumerate() {
        for g in 0..k {
            let i = f * k + g;
            assert_eq!(got[i * dims] as usize, s, "face {f}");
            assert!((got_offsets[i] - 1e-6 * s as f32).abs() < 1e-9, "face {f}");
        }
    }
    // Off: the wearer's body as it was.
    let plain = dress(
        &wearer,
        &body,
        &source_avatar,
        &TryOnConfig {
            inpaint: false,
            ..TryOnConfig::default()
        },
    )
    .unwrap();
    assert_eq!(plain.report.inpainted_body_faces, 0);
    assert_eq!(
        host(plain.avatar.body.features.val()),
        host(wearer.body.features.val())
    );
}

#[test]
fn the_seen_fraction_counts_views_the_body_itself_blocks() {
    // A sphere with a smaller one inside it (one mesh): every view of the inner sphere meets
    // the outer one; the outer sphere's faces see out along every horizontal view they face.
    let outer = icosphere(2, 0.3);
    let inner = icosphere(1, 0.1);
    let no = outer.positions.len() as u32;
    let mut positions = outer.positions.clone();
    positions.extend(&inner.positions);
    let mut faces = outer.faces.clone();
    faces.extend(inner.faces.iter().map(|f| f.map(|v| v + no)));
    let body = Mesh::new(positions, faces).unwrap();
    let dirs = view_directions(16, &[0.0]);
    let far = Mesh::new(
        vec![
            Vec3::splat(5.0),
            Vec3::new(5.1, 5.0, 5.0),
            Vec3::new(5.0, 5.1, 5.0),
        ],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let seen = seen_fractions(&body, &far, &dirs, 1.0)
        .unwrap()
        .with_garment;
    let normals = body.face_normals();
    for f in 0..body.face_count() {
        if f >= outer.face_count() {
            assert_eq!(seen[f], 0.0, "inner face {f}");
        } else if normals[f].y.abs() < 0.8 {
            assert_eq!(seen[f], 1.0, "outer face {f}");
        }
    }
    // Nothing is hidden by a garment that hides nothing.
    let hidden = covered_faces(&body, &far, &dirs, 1.0, 0.25).unwrap();
    assert!(hidden.iter().all(|&h| !h));
}

#[test]
fn dilation_adds_one_ring_of_edge_neighbours_per_step() {
    let mesh = icosphere(2, 1.0);
    let adjacency = pica::geometry::face_adjacency(&mesh);
    let mut one = vec![false; mesh.face_count()];
    one[7] = true;
    let ring1 = dilate_faces(&mesh, &one, 1);
    let mut expected: Vec<usize> = adjacency.row(7).iter().map(|&g| g as usize).collect();
    expected.push(7);
    expected.sort();
    let got: Vec<usize> = (0..ring1.len()).filter(|&f| ring1[f]).collect();
    assert_eq!(got, expected);
    assert_eq!(dilate_faces(&mesh, &one, 0), one);
    let ring2 = dilate_faces(&mesh, &one, 2);
    for f in 0..ring2.len() {
        let near = ring1[f] || adjacency.row(f).iter().any(|&g| ring1[g as usize]);
        assert_eq!(ring2[f], near, "face {f}");
    }
}

#[test]
fn dressing_refuses_a_garment_less_source_and_another_body_model() {
    let body = sphere_body(2);
    let wearer = avatar(&body, 0.0, None, 1);
    let bare = avatar(&body, 0.0, None, 2);
    let e = dress(&wearer, &body, &bare, &TryOnConfig::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("no clothing layer"), "{e}");
    let other_body = sphere_body(1);
    let other = avatar(&other_body, 0.0, Some(band(0.34, -0.2..0.05)), 2);
    let e = dress(&wearer, &body, &other, &TryOnConfig::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("different body models"), "{e}");
    let bad = TryOnConfig {
        margin: f32::NAN,
        ..TryOnConfig::default()
    };
    let source = avatar(&body, 0.0, Some(band(0.34, -0.2..0.05)), 2);
    let e = dress(&wearer, &body, &source, &bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("margin"), "{e}");
}

// ---------------------------------------------------------------- the CLI

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pica-tryon-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Two double-layer runs (different seeds) and a single-layer run on the tiny capture.
fn runs() -> &'static (PathBuf, PathBuf, PathBuf) {
    static RUNS: OnceLock<(PathBuf, PathBuf, PathBuf)> = OnceLock::new();
    RUNS.get_or_init(|| {
        let dir = tmp("runs");
        let capture = dir.join("capture");
        crate::common::generate_tiny_capture(&capture);
        let train = |name: &str, extra: &[&str]| {
            let run = dir.join(name);
            crate::common::train_tiny_run(&capture, &run, extra);
            run
        };
        (
            train("a", &[]),
            train("b", &["avatar.init_seed=7"]),
            train("bare", &["data.clothing=\"none\""]),
        )
    })
}

fn pica(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(args)
        .output()
        .expect("pica runs")
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

#[test]
fn cli_tryon_writes_the_turntable_the_side_by_side_and_the_report() {
    let (a, b, _) = runs();
    let out = tmp("cli");
    let o = pica(&[
        "tryon",
        "--avatar",
        &s(a),
        "--garment",
        &s(b),
        "--frames",
        "4",
        "--size",
        "48x40",
        "--obj",
        "--out",
        &s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sheet = image::open(out.join("side_by_side.png")).unwrap().to_rgb8();
    assert_eq!(sheet.dimensions(), (3 * 48, 40));
    // The three panels differ (A, B, A wearing B's garment are three renders).
    let panel = |k: u32| image::imageops::crop_imm(&sheet, 48 * k, 0, 48, 40).to_image();
    assert_ne!(panel(0), panel(2));
    assert_ne!(panel(1), panel(2));
    let frames: Vec<_> = (0..4)
        .map(|t| image::open(out.join(format!("frames/{t:04}.png"))).unwrap())
        .collect();
    assert_eq!(frames.len(), 4);
    assert!(out.join("animation.gif").exists());
    // The fitted garment: B's clothing mesh (same vertex count), on A's body.
    let b_loaded = pica::train::run::load_run(b, None).unwrap();
    let garment = pica::geometry::read_obj(&out.join("garment.obj")).unwrap();
    assert_eq!(
        garment.mesh.positions.len(),
        b_loaded.avatar.clothing.as_ref().unwrap().vertex_count()
    );
    assert!(out.join("obj/clothing_0003.obj").exists());
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("tryon.json")).unwrap()).unwrap();
    let inside = report["animation"]["inside"].as_array().unwrap();
    assert_eq!(inside.len(), 4);
    assert!(
        report["fit"]["inside_after_resolve"].as_f64().unwrap() <= 0.01,
        "{report}"
    );
    assert_eq!(report["animation"]["cloth"], "lbs");
}

#[test]
fn cli_tryon_refuses_a_garment_run_without_clothing_and_a_driver_without_motion() {
    let (a, _, bare) = runs();
    let out = tmp("bad");
    let o = pica(&[
        "tryon",
        "--avatar",
        &s(a),
        "--garment",
        &s(bare),
        "--out",
        &s(&out),
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("no clothing layer") && e.contains("--garment"),
        "{e}"
    );
    let o = pica(&[
        "tryon",
        "--avatar",
        &s(a),
        "--garment",
        &s(a),
        "--cloth",
        "solver",
        "--out",
        &s(&out),
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--motion"), "{e}");
}

// ---------------------------------------------------------------- portable avatar files

/// The run's avatar rendered from the capture's first camera in the rest pose.
fn render_rest(avatar: &Avatar, camera: &Camera) -> Vec<f32> {
    let pose = BodyParams::rest(avatar.body_tensors().joint_count());
    host(avatar.render_pose(&pose, camera, [0.0; 3]).unwrap().rgb)
}

#[test]
fn an_avatar_file_renders_as_its_run_and_carries_the_trained_weights() {
    use pica::avatar::file::load_avatar_file;
    let (_, b, _) = runs();
    let loaded = pica::train::run::load_run(b, None).unwrap();
    let path = tmp("file").join("b.avatar.npz");
    let info = pica::train::run::export_avatar(b, &loaded, &path).unwrap();
    assert_eq!(info.iterations, loaded.state.iteration);
    assert_eq!(info.body_gaussians, loaded.avatar.body.gaussian_count());
    let clothing = loaded.avatar.clothing.as_ref().unwrap().gaussian_count();
    assert!(clothing > 0);
    assert_eq!(info.clothing_gaussians, clothing);
    let file = load_avatar_file(&path, &device()).unwrap();
    assert_eq!(file.info, info);
    assert_eq!(file.avatar.config(), loaded.avatar.config());
    assert_eq!(file.avatar.frame_count(), loaded.avatar.frame_count());
    assert_eq!(file.body_model.v_template, loaded.init.body.v_template);
    assert_eq!(file.body_model.faces, loaded.init.body.faces);
    let camera = loaded.capture.cameras()[0].camera;
    let from_run = render_rest(&loaded.avatar, &camera);
    let from_file = render_rest(&file.avatar, &camera);
    assert_eq!(from_run, from_file, "the file renders exactly as its run");
    // … and it is the trained state, not a re-initialisation from the stored config.
    let fresh = Avatar::new(&loaded.init, loaded.avatar.config(), &device()).unwrap();
    let untrained = render_rest(&fresh, &camera);
    let diff = from_run
        .iter()
        .zip(&untrained)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(diff > 1e-4, "trained and fresh renders agree to {diff}");
    // The garment part of the round trip: the clothing template and its rest pose.
    let rest_run = loaded.avatar.rest_meshes().unwrap().clothing.unwrap();
    let rest_file = file.avatar.rest_meshes().unwrap().clothing.unwrap();
    assert_eq!(rest_run.positions, rest_file.positions);
    assert_eq!(rest_run.faces, rest_file.faces);
}

#[test]
fn a_bad_avatar_file_is_an_error_naming_the_file_and_the_entry() {
    use pica::avatar::file::load_avatar_file;
    use pica::io::npz::NpzOut;
    let (_, b, _) = runs();
    let loaded = pica::train::run::load_run(b, None).unwrap();
    let dir = tmp("badfile");
    let good = dir.join("good.npz");
    pica::train::run::export_avatar(b, &loaded, &good).unwrap();
    let err = |p: &Path| load_avatar_file(p, &device()).unwrap_err().to_string();
    // Another kind of .npz (a body model): not an avatar file.
    let body = dir.join("body.npz");
    loaded.init.body.save_npz(&body).unwrap();
    let e = err(&body);
    assert!(
        e.contains("body.npz") && e.contains("format") && e.contains("pica avatar export"),
        "{e}"
    );
    // Truncated: an error, not a panic.
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.join("cut.npz");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert!(err(&cut).contains("cut.npz"), "{}", err(&cut));
    // Pieces that do not fit together: a record that is not the avatar's, an unknown format.
    let write = |name: &str, format: &str, record: Vec<u8>| {
        let p = dir.join(name);
        let mut out = NpzOut::create(&p).unwrap();
        out.add_text("format", format).unwrap();
        let real = load_avatar_file(&good, &device()).unwrap();
        out.add_text("info", &serde_json::to_string(&real.info).unwrap())
            .unwrap();
        out.add_text(
            "avatar_config",
            &toml::to_string(real.avatar.config()).unwrap(),
        )
        .unwrap();
        out.set_prefix("body_model.");
        loaded.init.body.write_npz(&mut out).unwrap();
        out.set_prefix("poses.");
        loaded.init.poses.write_npz(&mut out).unwrap();
        out.set_prefix("");
        out.add("record", &ndarray::Array1::from(record)).unwrap();
        out.finish().unwrap();
        p
    };
    let e = err(&write("v2.npz", "pica-avatar/2", vec![0u8; 8]));
    assert!(e.contains("v2.npz") && e.contains("pica-avatar/1"), "{e}");
    let e = err(&write("record.npz", "pica-avatar/1", vec![1u8; 64]));
    assert!(e.contains("record.npz") && e.contains("record"), "{e}");
    // A single-layer record where the file lists no clothing is fine; here the record is the
    // double-layer avatar's but the clothing template is missing: the record does not fit.
    let e = err(&write(
        "noclothing.npz",
        "pica-avatar/1",
        loaded.avatar.record_bytes().unwrap(),
    ));
    assert!(e.contains("noclothing.npz") && e.contains("record"), "{e}");
}

#[test]
fn cli_tryon_and_animate_take_an_exported_avatar_file() {
    let (a, b, _) = runs();
    let dir = tmp("cli-file");
    let file = dir.join("b.avatar.npz");
    let o = pica(&["avatar", "export", "--run", &s(b), "--out", &s(&file)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("read back and checked"));
    // The garment from the file is the garment from the run: the same fit, vertex for vertex.
    let tryon = |garment: &Path, out: &Path| {
        let o = pica(&[
            "tryon",
            "--avatar",
            &s(a),
            "--garment",
            &s(garment),
            "--frames",
            "2",
            "--size",
            "32x32",
            "--no-gif",
            "--out",
            &s(out),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(out.join("garment.obj")).unwrap()
    };
    assert_eq!(tryon(b, &dir.join("run")), tryon(&file, &dir.join("file")));
    assert_eq!(
        std::fs::read(dir.join("run/side_by_side.png")).unwrap(),
        std::fs::read(dir.join("file/side_by_side.png")).unwrap()
    );
    // The file as the wearer and in `pica animate` (orbit view only: no capture cameras).
    let o = pica(&[
        "tryon",
        "--avatar",
        &s(&file),
        "--garment",
        &s(a),
        "--frames",
        "1",
        "--size",
        "32x32",
        "--no-gif",
        "--out",
        &s(&dir.join("wearer")),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let animate = |camera: &str| {
        pica(&[
            "animate",
            &s(&file),
            "--motion",
            "walk",
            "--frames",
            "2",
            "--cloth",
            "lbs",
            "--size",
            "32x32",
            "--no-gif",
            "--camera",
            camera,
            "--out",
            &s(&dir.join("anim")),
        ])
    };
    let o = animate("orbit");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("anim/frames/0001.png").exists());
    let o = animate("cam00");
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("avatar file") && e.contains("orbit"), "{e}");
}
