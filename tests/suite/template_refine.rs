//! The photometric refinement of the clothed template (`pica::avatar::template::photo_refine`):
//! a textured column with two lengthwise grooves, rendered by the repository's own rasterizer
//! from 24 cameras. The grooves are concave in every cross-section, so the visual hull provably
//! bridges them (it contains the column's convex hull in those sections); the refinement must
//! bring the groove surface measurably closer to the analytic truth and leave the convex flanks
//! where the hull already is.

use crate::common;

use glam::{Vec2, Vec3};
use ndarray::{Array2, Array3};
use pica::avatar::template::visual_hull::visual_hull;
use pica::avatar::template::{HullSettings, RefineOptions, SilhouetteView, refine_template};
use pica::capture::Camera;
use pica::geometry::{Mesh, TriangleBvh, face_cross};
use pica::synth::raster::{Shading, Surface, render};
use pica::synth::texture::{Texture, fractal_noise};
use pica::train::config::TrainConfig;
use std::f32::consts::PI;

const RADIUS: f32 = 0.2;
const GROOVE_DEPTH: f32 = 0.05;
/// Half-width of a groove (radians of the column's angle θ = atan2(z, x)).
const GROOVE_HALF: f32 = 0.45;
const GROOVES: [f32; 2] = [0.3, 0.3 + PI];
const BOTTOM: f32 = 0.75;
const TOP: f32 = 1.25;
const AXIS: Vec3 = Vec3::new(0.0, 1.0, 0.0);

/// Signed angle from `b` to `a`, in (−π, π].
fn angle_diff(a: f32, b: f32) -> f32 {
    let d = (a - b).rem_euclid(2.0 * PI);
    if d > PI { d - 2.0 * PI } else { d }
}

/// The angular distance of `theta` from the nearest groove centre.
fn groove_distance(theta: f32) -> f32 {
    GROOVES
        .iter()
        .map(|&c| angle_diff(theta, c).abs())
        .fold(f32::MAX, f32::min)
}

/// The column's radius at angle θ: `R − D cos²(π δ / 2w)` within `w` of a groove centre.
fn column_radius(theta: f32) -> f32 {
    let d = groove_distance(theta);
    if d < GROOVE_HALF {
        RADIUS - GROOVE_DEPTH * (PI * d / (2.0 * GROOVE_HALF)).cos().powi(2)
    } else {
        RADIUS
    }
}

/// The grooved column (closed: side grid and two cap fans) with per-corner UVs: `u` around,
/// `v` up the side; the caps map their plane.
fn grooved_column() -> (Mesh, Vec<[Vec2; 3]>) {
    let (segments, rows) = (192usize, 40usize);
    let mut positions = Vec::new();
    for i in 0..=rows {
        let y = BOTTOM + (TOP - BOTTOM) * i as f32 / rows as f32;
        for j in 0..segments {
            let theta = 2.0 * PI * j as f32 / segments as f32;
            let r = column_radius(theta);
            positions.push(Vec3::new(r * theta.cos(), y, r * theta.sin()));
        }
    }
    let bottom_centre = positions.len() as u32;
    positions.push(Vec3::new(0.0, BOTTOM, 0.0));
    let top_centre = positions.len() as u32;
    positions.push(Vec3::new(0.0, TOP, 0.0));
    let at = |i: usize, j: usize| (i * segments + j % segments) as u32;
    let side_uv =
        |i: usize, j: usize| Vec2::new(j as f32 / segments as f32, i as f32 / rows as f32);
    let cap_uv = |p: Vec3| Vec2::new(0.5 + p.x, 0.5 + p.z);
    let (mut faces, mut uvs) = (Vec::new(), Vec::new());
    for i in 0..rows {
        for j in 0..segments {
            // Outward winding: (up) × (around, θ from +x towards +z) is the outward radius.
            faces.push([at(i, j), at(i + 1, j), at(i, j + 1)]);
            uvs.push([side_uv(i, j), side_uv(i + 1, j), side_uv(i, j + 1)]);
            faces.push([at(i, j + 1), at(i + 1, j), at(i + 1, j + 1)]);
            uvs.push([side_uv(i, j + 1), side_uv(i + 1, j), side_uv(i + 1, j + 1)]);
        }
    }
    for j in 0..segments {
        let (a, b) = (at(0, j), at(0, j + 1));
        faces.push([bottom_centre, a, b]);
        let (c, d) = (at(rows, j), at(rows, j + 1));
        faces.push([top_centre, d, c]);
        let p = |v: u32| positions[v as usize];
        uvs.push([cap_uv(p(bottom_centre)), cap_uv(p(a)), cap_uv(p(b))]);
        uvs.push([cap_uv(p(top_centre)), cap_uv(p(d)), cap_uv(p(c))]);
    }
    (Mesh::new(positions, faces).unwrap(), uvs)
}

/// Two-colour fabric noise in 3 cm cells with a separate brightness noise.
fn column_texture() -> Texture {
    Texture::from_fn(512, 256, |u, v| {
        let hue = fractal_noise(Vec2::new(u * 40.0, v * 16.0), 7);
        let light = fractal_noise(Vec2::new(u * 40.0, v * 16.0) + 17.3, 11);
        Vec3::new(0.8, 0.2, 0.15).lerp(Vec3::new(0.9, 0.8, 0.3), hue) * (0.55 + 0.6 * light)
    })
}

/// 24 cameras on three rings (elevations −25°, 5°, 35°, eight each, offset 15° between rings)
/// 1.5 m from the column's centre, 128×128 (about 6 mm per pixel at the column).
fn column_cameras() -> Vec<Camera> {
    let mut cams = Vec::new();
    for (ring, elev) in [-25.0f32, 5.0, 35.0].iter().enumerate() {
        for i in 0..8 {
            let az = (i as f32 * 45.0 + ring as f32 * 15.0).to_radians();
            let el = elev.to_radians();
            let eye = AXIS + 1.5 * Vec3::new(el.cos() * az.cos(), el.sin(), el.cos() * az.sin());
            cams.push(Camera::look_at(eye, AXIS, Vec3::Y, 0.5, 128, 128).unwrap());
        }
    }
    cams
}

struct Scene {
    truth: Mesh,
    views: Vec<SilhouetteView>,
    images: Vec<Array3<f32>>,
    settings: HullSettings,
    hull: Mesh,
}

fn scene() -> Scene {
    let (truth, uvs) = grooved_column();
    let texture = column_texture();
    let surface = Surface {
        mesh: &truth,
        uvs: Some(&uvs),
        texture: &texture,
        label: 1.0,
    };
    let (mut views, mut images) = (Vec::new(), Vec::new());
    for camera in column_cameras() {
        let frame = render(&[surface], &camera, &Shading::default(), 2);
        let (w, h) = (frame.width as usize, frame.height as usize);
        let mask = Array2::from_shape_vec((h, w), frame.mask.clone()).unwrap();
        let rgb = Array3::from_shape_fn((h, w, 3), |(y, x, c)| frame.rgb[y * w + x][c]);
        views.push(SilhouetteView { camera, mask });
        images.push(rgb);
    }
    let settings = HullSettings {
        voxel_size: 0.01,
        max_misses: 0,
        min_views: 4,
        smooth_iterations: 5,
        target_faces: 4000,
    };
    let hull = visual_hull(
        &views,
        Vec3::new(-0.3, 0.65, -0.3),
        Vec3::new(0.3, 1.35, 0.3),
        &settings,
        &indicatif::ProgressBar::hidden(),
    )
    .unwrap()
    .mesh;
    Scene {
        truth,
        views,
        images,
        settings,
        hull,
    }
}

/// Mean distance from the selected vertices of `mesh` to the truth.
fn mean_distance(mesh: &Mesh, keep: &[bool], truth: &TriangleBvh) -> f32 {
    let points: Vec<Vec3> = (0..mesh.vertex_count())
        .filter(|&v| keep[v])
        .map(|v| mesh.positions[v])
        .collect();
    assert!(!points.is_empty());
    let closest = truth.closest_points(&points).unwrap();
    closest.iter().map(|c| c.distance).sum::<f32>() / closest.len() as f32
}

#[test]
fn photometric_refinement_digs_out_the_grooves_the_hull_bridges() {
    let scene = scene();
    let options = RefineOptions {
        enabled: true,
        ..RefineOptions::default()
    };
    let (refined, report) = refine_template(
        &scene.hull,
        &scene.views,
        &scene.images,
        &scene.settings,
        &options,
        &indicatif::ProgressBar::hidden(),
    )
    .unwrap();
    eprintln!("{}", serde_json::to_string_pretty(&report).unwrap());
    assert_eq!(refined.faces, scene.hull.faces);
    assert_eq!(report.levels.len(), options.levels);
    // Regions by the hull vertex's cylindrical coordinates, away from the caps: the grooves'
    // middle, and the convex flanks well away from them.
    let middle = |p: Vec3| (p.y - AXIS.y).abs() < 0.15;
    let theta = |p: Vec3| p.z.atan2(p.x);
    let in_groove: Vec<bool> = scene
        .hull
        .positions
        .iter()
        .map(|&p| middle(p) && groove_distance(theta(p)) < 0.7 * GROOVE_HALF)
        .collect();
    let on_flank: Vec<bool> = scene
        .hull
        .positions
        .iter()
        .map(|&p| middle(p) && groove_distance(theta(p)) > GROOVE_HALF + 0.3)
        .collect();
    let truth = TriangleBvh::new(&scene.truth).unwrap();
    let hull_groove = mean_distance(&scene.hull, &in_groove, &truth);
    let refined_groove = mean_distance(&refined, &in_groove, &truth);
    let hull_flank = mean_distance(&scene.hull, &on_flank, &truth);
    let refined_flank = mean_distance(&refined, &on_flank, &truth);
    let flank_moves: Vec<f32> = (0..refined.vertex_count())
        .filter(|&v| on_flank[v])
        .map(|v| refined.positions[v].distance(scene.hull.positions[v]))
        .collect();
    let flank_mean_move = flank_moves.iter().sum::<f32>() / flank_moves.len() as f32;
    eprintln!(
        "groove: hull {hull_groove:.4} m -> refined {refined_groove:.4} m ({} vertices); flank: \
         hull {hull_flank:.4} m -> refined {refined_flank:.4} m, mean move {flank_mean_move:.4} m \
         ({} vertices)",
        in_groove.iter().filter(|&&k| k).count(),
        flank_moves.len()
    );
    // The hull bridges the grooves (5 cm deep): its groove vertices are centimetres off.
    assert!(hull_groove > 0.015, "{hull_groove}");
    // The refinement must recover most of that.
    assert!(
        refined_groove < 0.5 * hull_groove,
        "groove {hull_groove} -> {refined_groove}"
    );
    // The convex flanks were right and stay so.
    assert!(flank_mean_move < 0.003, "{flank_mean_move}");
    assert!(
        refined_flank < hull_flank + 0.002,
        "{hull_flank} -> {refined_flank}"
    );
    // No face flipped or collapsed.
    for f in 0..refined.face_count() {
        let (now, before) = (face_cross(&refined, f), face_cross(&scene.hull, f));
        assert!(now.dot(before) > 0.0, "face {f} flipped");
    }
    assert!(report.min_face_cos > 0.0, "{}", report.min_face_cos);
    assert!(report.vertices_moved > 0);
    assert!(report.levels[0].vertices_seen > refined.vertex_count() / 2);
    assert!(report.levels[0].vertices_matched > refined.vertex_count() / 2);
}

#[test]
fn refinement_options_and_inputs_are_checked() {
    let root = common::root();
    for (set, key) in [
        (
            "data.template.refine.levels=0",
            "data.template.refine.levels",
        ),
        (
            "data.template.refine.max_inward=-0.01",
            "data.template.refine.max_inward",
        ),
        (
            "data.template.refine.max_face_turn_deg=120.0",
            "data.template.refine.max_face_turn_deg",
        ),
        (
            "data.template.refine.min_views=20",
            "data.template.refine.min_views",
        ),
        ("data.template.refine.depth=0.1", "depth"),
    ] {
        let err = pica::config::load_config::<TrainConfig>(
            &root.join("configs/test.toml"),
            &[set.to_string()],
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains(key), "{set}: {err}");
    }
    let on = pica::config::load_config::<TrainConfig>(
        &root.join("configs/test.toml"),
        &["data.template.refine.enabled=true".to_string()],
    )
    .unwrap();
    assert!(on.data.template.refine.enabled);
    assert!(!RefineOptions::default().enabled, "off by default");
    // Images that do not match the views.
    let camera =
        Camera::look_at(Vec3::new(0.0, 0.0, 2.0), Vec3::ZERO, Vec3::Y, 0.5, 16, 16).unwrap();
    let views = vec![SilhouetteView {
        camera,
        mask: Array2::zeros((16, 16)),
    }];
    let mesh = pica::geometry::icosphere(1, 0.2);
    let settings = HullSettings {
        voxel_size: 0.01,
        max_misses: 0,
        min_views: 1,
        smooth_iterations: 0,
        target_faces: 0,
    };
    let progress = indicatif::ProgressBar::hidden();
    let options = RefineOptions::default();
    let err = refine_template(&mesh, &views, &[], &settings, &options, &progress)
        .unwrap_err()
        .to_string();
    assert!(err.contains("one image per view"), "{err}");
    let err = refine_template(
        &mesh,
        &views,
        &[Array3::zeros((8, 16, 3))],
        &settings,
        &options,
        &progress,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("16x16x3"), "{err}");
}
