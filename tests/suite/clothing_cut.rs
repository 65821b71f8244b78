//! The clothing template cut from the full body by cloth-mask voting (`pica::avatar::clothing_cut`):
//! occluded vertices do not vote (a hand-made two-plane scene), the cut on the tiny synthetic
//! capture matches the body region its ground-truth skirt covers, stays off the head and arms,
//! shrinks monotonically with the threshold, and bad inputs give errors naming what is missing.

use crate::common;

use glam::{Mat3, Vec3};
use ndarray::Array2;
use pica::avatar::clothing_cut::{
    ClothingCut, CutOptions, CutStats, DepthBuffer, FaceVote, VertexVotes, clean_faces,
    cut_clothing, cut_from_votes, observe,
};
use pica::body::{BodyModel, BodySequence};
use pica::capture::{Camera, Capture};
use pica::geometry::{Mesh, read_obj};
use pica::train::config::{ClothingSource, DataConfig, TrainConfig};
use pica::train::data::{avatar_init, body_model_path, fit_sequence, open_capture, select_frames};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pica-cut-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The tiny synthetic capture, generated once per test binary.
fn capture_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tmp("capture");
        let cfg = pica::synth::capture::SynthConfig::load(
            Some(&root().join("configs/synth-tiny.toml")),
            &[],
        )
        .unwrap();
        std::env::set_current_dir(root()).unwrap();
        pica::synth::capture::generate(&cfg, &dir, false).unwrap();
        dir
    })
}

/// Capture (all cameras voting), body model and fitted poses, as `pica avatar cut` opens them.
fn inputs(dir: &Path) -> (Capture, BodyModel, BodySequence) {
    let data = DataConfig {
        train_views: 0,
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

fn run_cut(options: &CutOptions) -> (ClothingCut, BodyModel) {
    let (capture, body, poses) = inputs(capture_dir());
    (
        cut_clothing(&body, &poses, &capture, options).unwrap(),
        body,
    )
}

// ---------------------------------------------------------------- visibility on a hand-made scene

/// A square of side `2·half` at depth `z` facing −z (towards a camera at the origin looking +z),
/// as a 3×3 vertex grid (8 triangles), offset by `base` in the vertex numbering.
fn square(half: f32, z: f32, base: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    for j in 0..3 {
        for i in 0..3 {
            p.push(Vec3::new(
                -half + half * i as f32,
                -half + half * j as f32,
                z,
            ));
        }
    }
    let mut f = Vec::new();
    for j in 0..2u32 {
        for i in 0..2u32 {
            let a = base + j * 3 + i;
            f.push([a, a + 1, a + 4]);
            f.push([a, a + 4, a + 3]);
        }
    }
    (p, f)
}

fn camera(size: u32) -> Camera {
    let f = size as f32;
    Camera::new(
        Mat3::IDENTITY,
        Vec3::ZERO,
        f,
        f,
        size as f32 / 2.0,
        size as f32 / 2.0,
        size,
        size,
    )
    .unwrap()
}

/// A near plane (z = 1, half-size 0.2) in front of a far plane (z = 2, half-size 0.9): the far
/// plane's centre vertices hide behind the near plane and must not vote; its corners are seen.
fn two_planes() -> (Mesh, Vec<Vec3>) {
    let (mut p, mut f) = square(0.2, 1.0, 0);
    let (p2, f2) = square(0.9, 2.0, 9);
    p.extend(p2);
    f.extend(f2);
    let n = p.len();
    (Mesh::new(p, f).unwrap(), vec![Vec3::NEG_Z; n])
}

#[test]
fn occluded_vertices_do_not_vote() {
    let (mesh, normals) = two_planes();
    let cam = camera(64);
    let mask = Array2::from_elem((64, 64), 1.0f32);
    let seen = observe(&mesh, &normals, &cam, &mask, 0.02).unwrap();
    // Near plane: all 9 visible, all on cloth.
    assert!(seen[..9].iter().all(|s| *s == Some(true)), "{seen:?}");
    // Far plane: vertex 9 + 4 (its centre, on the axis) hides behind the near plane; its
    // corners and edge midpoints (0.45 rad off-axis at 0.9/2) are outside the near square's
    // footprint (0.2/1) and visible.
    assert_eq!(seen[13], None, "centre of the far plane is occluded");
    for k in [9, 10, 11, 12, 14, 15, 16, 17] {
        assert_eq!(seen[k], Some(true), "far vertex {k} is visible");
    }
    // Without the near plane the far centre is seen.
    let far = Mesh::new(
        mesh.positions[9..].to_vec(),
        mesh.faces[8..].iter().map(|f| f.map(|v| v - 9)).collect(),
    )
    .unwrap();
    let seen_far = observe(&far, &normals[9..], &cam, &mask, 0.02).unwrap();
    assert_eq!(seen_far[4], Some(true));
}

#[test]
fn mask_values_and_back_faces_decide_the_observation() {
    let (mesh, normals) = two_planes();
    let cam = camera(64);
    // Cloth only on the left half of the image (x < 32).
    let mut mask = Array2::zeros((64, 64));
    mask.slice_mut(ndarray::s![.., ..32]).fill(1.0f32);
    let seen = observe(&mesh, &normals, &cam, &mask, 0.02).unwrap();
    // Far plane column i = 0 is at x < 0 (left in the image), i = 2 right.
    assert_eq!(seen[9], Some(true));
    assert_eq!(seen[11], Some(false));
    // Normals turned away from the camera: nothing is visible.
    let flipped: Vec<Vec3> = normals.iter().map(|n| -*n).collect();
    let seen = observe(&mesh, &flipped, &cam, &mask, 0.02).unwrap();
    assert!(seen.iter().all(Option::is_none));
    // A mask of the wrong size is an error naming the sizes.
    let err = observe(&mesh, &normals, &cam, &Array2::zeros((32, 64)), 0.02).unwrap_err();
    assert!(err.to_string().contains("64x32"), "{err}");
}

#[test]
fn depth_buffer_holds_the_nearest_surface() {
    let (mesh, _) = two_planes();
    let cam = camera(64);
    let buf = DepthBuffer::render(&mesh.positions, &mesh.faces, &cam);
    let at = |x: f32, y: f32| buf.at(glam::Vec2::new(x, y)).unwrap();
    assert!((at(32.0, 32.0) - 1.0).abs() < 1e-5, "centre: near plane");
    assert!((at(5.0, 5.0) - 2.0).abs() < 1e-5, "corner: far plane");
    assert_eq!(at(1.0, 1.0), f32::INFINITY, "outside both squares");
    // The near square covers |x − 32| < 0.2·64 = 12.8 px; the far one |x − 32| < 28.8 px.
    let near = buf
        .depth
        .iter()
        .filter(|&&d| (d - 1.0).abs() < 1e-5)
        .count();
    assert!(
        (near as f32 - 25.6f32.powi(2)).abs() < 60.0,
        "{near} near pixels"
    );
    assert_eq!(buf.at(glam::Vec2::new(64.5, 3.0)), None);
}

// ---------------------------------------------------------------- voting and clean-up on a grid

/// A flat n × n vertex grid on z = 0 with 2 (n − 1)² faces.
fn grid(n: u32) -> Mesh {
    let mut p = Vec::new();
    for j in 0..n {
        for i in 0..n {
            p.push(Vec3::new(i as f32, j as f32, 0.0));
        }
    }
    let mut f = Vec::new();
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let a = j * n + i;
            f.push([a, a + 1, a + n + 1]);
            f.push([a, a + n + 1, a + n]);
        }
    }
    Mesh::new(p, f).unwrap()
}

fn votes_where(mesh: &Mesh, cloth: impl Fn(Vec3) -> bool) -> Vec<VertexVotes> {
    mesh.positions
        .iter()
        .map(|&p| VertexVotes {
            seen: 4,
            cloth: if cloth(p) { 4 } else { 0 },
        })
        .collect()
}

#[test]
fn small_components_are_dropped_holes_filled_and_dilation_grows_one_ring() {
    let mesh = grid(12);
    // A big block x ≤ 6 and a lone cloth vertex at (10, 10): its faces do not reach a majority.
    let votes = votes_where(&mesh, |p| p.x <= 6.0);
    let options = CutOptions {
        min_component_faces: 5,
        margin: 0.0,
        ..CutOptions::default()
    };
    let base = cut_from_votes(&mesh, votes.clone(), &options).unwrap();
    // Majority: every face with two corners in x ≤ 6 — columns 0..6 of cells (6 · 11 · 2) plus
    // the lower-left triangle [a, a+n+1, a+n] of column 6? Its corners are x = 6, 7, 6 → yes.
    assert_eq!(base.stats.faces_voted, 6 * 11 * 2 + 11);
    let all = cut_from_votes(
        &mesh,
        votes.clone(),
        &CutOptions {
            face_vote: FaceVote::All,
            ..options.clone()
        },
    )
    .unwrap();
    assert_eq!(all.stats.faces_voted, 6 * 11 * 2);
    // A small separate island of 2 faces is dropped.
    let island = votes_where(&mesh, |p| {
        p.x <= 6.0 || (p.x >= 9.0 && p.y >= 9.0 && p.y <= 10.0 && p.x <= 10.0)
    });
    let cut = cut_from_votes(
        &mesh,
        island,
        &CutOptions {
            min_component_faces: 20,
            ..options.clone()
        },
    )
    .unwrap();
    assert!(
        cut.stats.faces_dropped > 0 && cut.stats.components == 1,
        "{:?}",
        cut.stats
    );
    assert!(cut.mesh.positions.iter().all(|p| p.x <= 7.0));
    // Vertex map: ascending body vertices, positions equal (margin 0).
    assert!(cut.body_vertex.windows(2).all(|w| w[0] < w[1]));
    for (i, &v) in cut.body_vertex.iter().enumerate() {
        assert_eq!(cut.mesh.positions[i], mesh.positions[v as usize]);
    }
    // Hole filling: one face cleared in the block is restored.
    let mut faces = vec![false; mesh.face_count()];
    for (f, tri) in mesh.faces.iter().enumerate() {
        faces[f] = tri.iter().all(|&v| mesh.positions[v as usize].x <= 6.0);
    }
    let hole = mesh
        .faces
        .iter()
        .position(|t| {
            t.iter().all(|&v| {
                let p = mesh.positions[v as usize];
                (2.0..=3.0).contains(&p.x) && (2.0..=3.0).contains(&p.y)
            })
        })
        .unwrap();
    faces[hole] = false;
    let mut stats = CutStats::default();
    clean_faces(&mesh, &mut faces, &options, &mut stats);
    assert!(faces[hole]);
    assert_eq!(stats.faces_filled, 1);
    // Dilation by one ring adds exactly the faces touching the block's boundary column x = 6.
    let before = faces.clone();
    let mut stats = CutStats::default();
    clean_faces(
        &mesh,
        &mut faces,
        &CutOptions {
            dilate: 1,
            ..options.clone()
        },
        &mut stats,
    );
    let touching = (0..mesh.face_count())
        .filter(|&f| {
            !before[f]
                && mesh.faces[f]
                    .iter()
                    .any(|&v| mesh.positions[v as usize].x == 6.0)
        })
        .count();
    assert_eq!(stats.faces_dilated, touching);
    assert_eq!(touching, 22); // both triangles of each of the 11 cells of column 6
}

#[test]
fn margin_pushes_vertices_along_normals() {
    let mesh = grid(6);
    let votes = votes_where(&mesh, |_| true);
    let cut = cut_from_votes(
        &mesh,
        votes,
        &CutOptions {
            margin: 0.01,
            min_component_faces: 1,
            ..CutOptions::default()
        },
    )
    .unwrap();
    let normal = mesh.vertex_normals()[0];
    for (i, &v) in cut.body_vertex.iter().enumerate() {
        let d = cut.mesh.positions[i] - mesh.positions[v as usize];
        assert!((d - 0.01 * normal).length() < 1e-6);
    }
}

#[test]
fn nothing_voted_is_an_error_naming_the_threshold() {
    let mesh = grid(6);
    let err = cut_from_votes(&mesh, votes_where(&mesh, |_| false), &CutOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("threshold"), "{err}");
}

// ---------------------------------------------------------------- the synthetic capture

/// Body vertices the ground-truth skirt covers at rest: between its hem and waist heights and
/// inside its radius at that height (the largest radial distance of garment vertices within one
/// row spacing), around the garment's vertical axis.
fn covered_by_skirt(rest: &Mesh, garment: &Mesh) -> Vec<bool> {
    let (lo, hi) = garment.bounds().unwrap();
    let axis = glam::Vec2::new((lo.x + hi.x) / 2.0, (lo.z + hi.z) / 2.0);
    let radial = |p: Vec3| (glam::Vec2::new(p.x, p.z) - axis).length();
    let band = (hi.y - lo.y) / 8.0;
    rest.positions
        .iter()
        .map(|&p| {
            if p.y < lo.y || p.y > hi.y {
                return false;
            }
            let r = garment
                .positions
                .iter()
                .filter(|g| (g.y - p.y).abs() <= band)
                .map(|&g| radial(g))
                .fold(0.0f32, f32::max);
            radial(p) <= r
        })
        .collect()
}

fn garment() -> Mesh {
    read_obj(&capture_dir().join("garment_template.obj"))
        .unwrap()
        .mesh
}

fn iou(truth: &[bool], vertices: &[u32]) -> f64 {
    let mut mine = vec![false; truth.len()];
    for &v in vertices {
        mine[v as usize] = true;
    }
    let inter = (0..truth.len()).filter(|&i| truth[i] && mine[i]).count();
    let union = (0..truth.len()).filter(|&i| truth[i] || mine[i]).count();
    inter as f64 / union as f64
}

#[test]
fn cut_matches_the_ground_truth_skirt_region() {
    let (cut, body) = run_cut(&CutOptions::default());
    let rest = body.template_mesh();
    let truth = covered_by_skirt(&rest, &garment());
    let voted: Vec<u32> = (0..cut.votes.len() as u32)
        .filter(|&v| cut.votes[v as usize].is_clothing(&CutOptions::default()))
        .collect();
    let (all, _) = run_cut(&CutOptions {
        face_vote: FaceVote::All,
        ..CutOptions::default()
    });
    let (mesh_iou, vote_iou, all_iou) = (
        iou(&truth, &cut.body_vertex),
        iou(&truth, &voted),
        iou(&truth, &all.body_vertex),
    );
    eprintln!(
        "IoU against the skirt region ({} vertices): cut mesh {mesh_iou:.3} ({} vertices), \
         vertex vote {vote_iou:.3} ({}), all-corners cut {all_iou:.3} ({}); {:?}",
        truth.iter().filter(|&&t| t).count(),
        cut.body_vertex.len(),
        voted.len(),
        all.body_vertex.len(),
        cut.stats
    );
    // Measured: 0.725 (majority cut), see the report; the vertex vote alone is tighter.
    assert!(mesh_iou > 0.65, "cut mesh IoU {mesh_iou:.3}");
    assert!(vote_iou > 0.7, "vertex vote IoU {vote_iou:.3}");
    assert!(all_iou > 0.7, "all-corners IoU {all_iou:.3}");
    assert_eq!(cut.stats.frames, vec![0, 4]);
    assert_eq!(cut.stats.views, 12);
    assert_eq!(cut.stats.components, 1);
}

#[test]
fn cut_stays_off_the_head_and_arms_and_outside_the_body() {
    let options = CutOptions::default();
    let (cut, body) = run_cut(&options);
    let rest = body.template_mesh();
    let g = garment();
    // Every cut vertex (at the body, before the margin) lies near the skirt's height band:
    // measured 14 cm below the hem (from the 30° cameras the flared hem hides the shins, which
    // the body-only z-buffer cannot know) and 7 cm above the waist; the head (above +0.6 m) and
    // the feet (below −0.7 m) are far outside the allowed 20 cm.
    let (lo, hi) = g.bounds().unwrap();
    let (ymin, ymax) = cut
        .body_vertex
        .iter()
        .map(|&v| rest.positions[v as usize].y)
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
    eprintln!(
        "cut heights {ymin:.3}..{ymax:.3} m, skirt {:.3}..{:.3} m, body {:.3}..{:.3} m",
        lo.y,
        hi.y,
        rest.bounds().unwrap().0.y,
        rest.bounds().unwrap().1.y
    );
    assert!(ymin > lo.y - 0.2 && ymax < hi.y + 0.2);
    // No cut vertex is dominated by a head, neck, arm or hand joint.
    for &v in &cut.body_vertex {
        let row = body.weights.row(v as usize);
        let k = (0..row.len())
            .max_by(|&a, &b| row[a].total_cmp(&row[b]))
            .unwrap();
        let name = body.joint_names[k].to_lowercase();
        for part in ["head", "neck", "arm", "hand", "shoulder", "finger", "thumb"] {
            assert!(!name.contains(part), "vertex {v} belongs to {name}");
        }
    }
    // Margin: each vertex sits `margin` out along the body normal.
    let normals = rest.vertex_normals();
    for (i, &v) in cut.body_vertex.iter().enumerate() {
        let d = cut.mesh.positions[i] - rest.positions[v as usize];
        assert!((d - options.margin as f32 * normals[v as usize]).length() < 1e-4);
    }
}

#[test]
fn a_higher_threshold_gives_a_subset() {
    let opts = |threshold: f64| CutOptions {
        threshold,
        min_component_faces: 1,
        fill_holes: false,
        ..CutOptions::default()
    };
    let (low, _) = run_cut(&opts(0.3));
    let (high, _) = run_cut(&opts(0.8));
    assert!(high.body_face.len() < low.body_face.len());
    assert!(
        high.body_face
            .iter()
            .all(|f| low.body_face.binary_search(f).is_ok())
    );
    let (more_views, _) = run_cut(&CutOptions {
        min_views: 6,
        ..opts(0.3)
    });
    assert!(
        more_views
            .body_face
            .iter()
            .all(|f| low.body_face.binary_search(f).is_ok())
    );
}

#[test]
fn training_can_take_the_clothing_from_the_cut() {
    let mut cfg: TrainConfig = pica::config::load_config(
        &root().join("configs/test.toml"),
        &[
            "data.clothing=\"cut\"".to_string(),
            "data.cut.margin=0.01".to_string(),
        ],
    )
    .unwrap();
    assert_eq!(cfg.data.clothing, ClothingSource::Cut);
    assert_eq!(cfg.data.cut.margin, 0.01);
    cfg.data.train_views = 4;
    let capture = open_capture(capture_dir(), &cfg.data).unwrap();
    let init = avatar_init(&capture, &cfg.data).unwrap();
    let clothing = init.clothing.unwrap();
    assert!(clothing.face_count() > 50 && clothing.face_count() < init.body.faces.len());
    // A bad key in [data.cut] names it.
    let err = pica::config::load_config::<TrainConfig>(
        &root().join("configs/test.toml"),
        &["data.cut.threshold=1.5".to_string()],
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("data.cut.threshold"), "{err}");
}

#[test]
fn bad_inputs_name_what_is_missing() {
    let (capture, body, poses) = inputs(capture_dir());
    // Frames not in the capture.
    let err = cut_clothing(
        &body,
        &poses,
        &capture,
        &CutOptions {
            frames: vec![999],
            ..CutOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("data.cut.frames") && err.contains("999"),
        "{err}"
    );
    // Poses that do not match the capture's frames.
    let short = select_frames(&poses, &[0, 1]).unwrap();
    let err = cut_clothing(&body, &short, &capture, &CutOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("one row per selected capture frame"), "{err}");
    // A capture without cloth masks.
    let copy = tmp("no-masks");
    common::copy_dir(capture_dir(), &copy);
    std::fs::remove_dir_all(copy.join("cloth_masks")).unwrap();
    let (capture, body, poses) = inputs(&copy);
    let err = cut_clothing(&body, &poses, &capture, &CutOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("cloth_masks"), "{err}");
    let _ = std::fs::remove_dir_all(&copy);
}

#[test]
fn cli_writes_the_obj_and_prints_the_votes() {
    let out = tmp("cli");
    std::fs::create_dir_all(&out).unwrap();
    let obj = out.join("clothing.obj");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(["avatar", "cut", "--capture"])
        .arg(capture_dir())
        .arg("--out")
        .arg(&obj)
        .args(["--set", "data.cut.threshold=0.6", "--votes"])
        .arg(out.join("votes.csv"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("voted 12 views"), "{stdout}");
    let (direct, _) = run_cut(&CutOptions {
        threshold: 0.6,
        ..CutOptions::default()
    });
    let written = read_obj(&obj).unwrap().mesh;
    assert_eq!(written.faces, direct.mesh.faces);
    assert_eq!(written.vertex_count(), direct.mesh.vertex_count());
    let csv = std::fs::read_to_string(out.join("votes.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), direct.votes.len());
    for (v, row) in rows.iter().enumerate() {
        assert_eq!(row[1].parse::<u32>().unwrap(), direct.votes[v].seen);
        assert_eq!(row[2].parse::<u32>().unwrap(), direct.votes[v].cloth);
        let index: i64 = row[4].parse().unwrap();
        assert_eq!(
            index >= 0,
            direct.body_vertex.binary_search(&(v as u32)).is_ok()
        );
    }
    // A bad override names the key.
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(["avatar", "cut", "--capture"])
        .arg(capture_dir())
        .arg("--out")
        .arg(&obj)
        .args(["--set", "data.cut.min_views=0"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("data.cut.min_views"));
    let _ = std::fs::remove_dir_all(&out);
}
