//! Tests of the skinning transfer of body weights to clothing points
//! (`pica::avatar::transfer_weights`, `[avatar.skinning]`): partition of unity, the nearest
//! vertex's weights on a region of constant weights, a blend between two legs, determinism,
//! and the config's validation.

use glam::Vec3;
use ndarray::{Array2, Array3};
use pica::avatar::{AvatarConfig, SkinningConfig, SkinningTransfer, transfer_weights};
use pica::body::BodyModel;
use pica::geometry::{Mesh, PointTree, icosphere};

/// A body from `mesh` with per-vertex weights `weights(p)` over three joints (root, a, b).
fn body_from(mesh: &Mesh, weights: impl Fn(Vec3) -> [f32; 3]) -> BodyModel {
    let v = mesh.vertex_count();
    let mut v_template = Array2::zeros((v, 3));
    let mut w = Array2::zeros((v, 3));
    for (i, p) in mesh.positions.iter().enumerate() {
        for c in 0..3 {
            v_template[[i, c]] = p[c];
        }
        for (k, x) in weights(*p).into_iter().enumerate() {
            w[[i, k]] = x;
        }
    }
    let model = BodyModel {
        v_template,
        faces: mesh.faces.clone(),
        shapedirs: Array3::zeros((v, 3, 0)),
        exprdirs: Array3::zeros((v, 3, 0)),
        posedirs: None,
        j_regressor: Array2::from_elem((3, v), 1.0 / v as f32),
        weights: w,
        parents: vec![-1, 0, 0],
        joint_names: vec!["root".into(), "a".into(), "b".into()],
    };
    model
        .validate(std::path::Path::new("test body"))
        .expect("valid test body");
    model
}

/// Two "legs": spheres of radius 0.08 at x = ±0.15, the left one skinned to joint 1 and the
/// right one to joint 2.
fn two_legs() -> BodyModel {
    let left = icosphere(2, 0.08);
    let mut positions: Vec<Vec3> = left
        .positions
        .iter()
        .map(|p| *p + Vec3::new(-0.15, 0.0, 0.0))
        .collect();
    let n = positions.len() as u32;
    positions.extend(
        left.positions
            .iter()
            .map(|p| *p + Vec3::new(0.15, 0.0, 0.0)),
    );
    let mut faces = left.faces.clone();
    faces.extend(left.faces.iter().map(|f| f.map(|v| v + n)));
    let mesh = Mesh::new(positions, faces).unwrap();
    body_from(&mesh, |p| {
        if p.x < 0.0 {
            [0.0, 1.0, 0.0]
        } else {
            [0.0, 0.0, 1.0]
        }
    })
}

fn smoothed() -> SkinningConfig {
    SkinningConfig {
        transfer: SkinningTransfer::Smoothed,
        radius: 0.02,
        distance_scale: 1.0,
        samples: 256,
    }
}

fn nearest() -> SkinningConfig {
    SkinningConfig {
        transfer: SkinningTransfer::Nearest,
        ..smoothed()
    }
}

/// Points around a sphere of radius 0.3 at distances 0–0.1 m.
fn shell_points() -> Vec<Vec3> {
    icosphere(1, 1.0)
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| *p * (0.3 + 0.01 * (i % 11) as f32))
        .collect()
}

fn blended_sphere() -> BodyModel {
    body_from(&icosphere(2, 0.3), |p| {
        let s = ((p.y + 0.3) / 0.6).clamp(0.0, 1.0);
        [0.2, 0.8 * s, 0.8 * (1.0 - s)]
    })
}

#[test]
fn transferred_weights_are_a_partition_of_unity() {
    let body = blended_sphere();
    let points = shell_points();
    for config in [nearest(), smoothed()] {
        let w = transfer_weights(&body, &points, &config).unwrap();
        assert_eq!(w.dim(), (points.len(), 3));
        for (i, row) in w.outer_iter().enumerate() {
            let sum: f32 = row.sum();
            assert!((sum - 1.0).abs() < 1e-5, "{config:?} row {i} sums to {sum}");
            assert!(row.iter().all(|&x| (0.0..=1.0 + 1e-6).contains(&x)));
        }
    }
}

#[test]
fn nearest_transfer_copies_the_nearest_vertex_and_smoothed_keeps_constant_regions() {
    // Weights constant (joint 1) on the upper half, joint 2 below y = −0.1.
    let sphere = icosphere(2, 0.3);
    let body = body_from(&sphere, |p| {
        if p.y > -0.1 {
            [0.0, 1.0, 0.0]
        } else {
            [0.0, 0.0, 1.0]
        }
    });
    let tree = PointTree::new(&sphere.positions).unwrap();
    let points = shell_points();
    let w = transfer_weights(&body, &points, &nearest()).unwrap();
    for (i, p) in points.iter().enumerate() {
        let j = tree.nearest(*p).unwrap().index as usize;
        assert_eq!(w.row(i), body.weights.row(j), "point {i}");
    }
    // Near the top pole every sample's nearest vertex lies in the constant region.
    let top = [Vec3::new(0.0, 0.32, 0.0), Vec3::new(0.05, 0.3, 0.02)];
    let w = transfer_weights(&body, &top, &smoothed()).unwrap();
    for (i, p) in top.iter().enumerate() {
        let j = tree.nearest(*p).unwrap().index as usize;
        assert_eq!(w.row(i), body.weights.row(j), "top point {i}");
        assert_eq!(w.row(i).to_vec(), vec![0.0, 1.0, 0.0]);
    }
}

#[test]
fn a_point_between_two_legs_blends_both_legs() {
    let body = two_legs();
    // Midway between the legs, slightly off the symmetry plane so the nearest vertex is one leg.
    let mid = [Vec3::new(0.004, 0.0, 0.0), Vec3::new(-0.004, -0.03, 0.01)];
    let near = transfer_weights(&body, &mid, &nearest()).unwrap();
    assert_eq!(
        near.row(0).to_vec(),
        vec![0.0, 0.0, 1.0],
        "nearest: right leg"
    );
    assert_eq!(
        near.row(1).to_vec(),
        vec![0.0, 1.0, 0.0],
        "nearest: left leg"
    );
    let smooth = transfer_weights(&body, &mid, &smoothed()).unwrap();
    for i in 0..2 {
        let (a, b) = (smooth[[i, 1]], smooth[[i, 2]]);
        assert!(
            (0.3..=0.7).contains(&a) && (0.3..=0.7).contains(&b),
            "point {i}: a blend of both legs, got ({a}, {b})"
        );
    }
    // A point on the outside of the left leg stays on the left leg.
    let outer = [Vec3::new(-0.24, 0.0, 0.0)];
    let w = transfer_weights(&body, &outer, &smoothed()).unwrap();
    assert!(w[[0, 1]] > 0.99, "outer point: {:?}", w.row(0));
}

#[test]
fn smoothed_transfer_is_deterministic_and_smooth() {
    let body = blended_sphere();
    let points = shell_points();
    let a = transfer_weights(&body, &points, &smoothed()).unwrap();
    let b = transfer_weights(&body, &points, &smoothed()).unwrap();
    assert_eq!(a, b);
    // The smoothed weights vary continuously: points 2 mm apart agree closely.
    let close = [Vec3::new(0.0, 0.0, 0.31), Vec3::new(0.0, 0.002, 0.31)];
    let w = transfer_weights(&body, &close, &smoothed()).unwrap();
    let gap: f32 = (0..3).map(|k| (w[[0, k]] - w[[1, k]]).abs()).sum();
    assert!(gap < 0.05, "points 2 mm apart: weights differ by {gap}");
}

#[test]
fn skinning_config_parses_and_rejects_bad_values() {
    let parse = |text: &str| {
        pica::config::parse_config::<AvatarConfig>(std::path::Path::new("avatar.toml"), text, &[])
    };
    let c = parse("[skinning]\ntransfer = \"smoothed\"\n").unwrap();
    assert_eq!(c.skinning.transfer, SkinningTransfer::Smoothed);
    let c = parse("[skinning]\nradius = 0.05\nsamples = 64\n").unwrap();
    assert_eq!(
        c.skinning.transfer,
        SkinningTransfer::Nearest,
        "PICA's default"
    );
    assert_eq!((c.skinning.radius, c.skinning.samples), (0.05, 64));
    for (text, key) in [
        ("[skinning]\nsamples = 0\n", "skinning.samples"),
        ("[skinning]\nradius = 0.0\n", "skinning.radius"),
        (
            "[skinning]\ndistance_scale = -1.0\n",
            "skinning.distance_scale",
        ),
    ] {
        let e = parse(text).unwrap_err().to_string();
        assert!(e.contains(key) && e.contains("avatar.toml"), "{text}: {e}");
    }
    let e = parse("[skinning]\ntransfer = \"closest\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("nearest") || e.contains("transfer"), "{e}");
}
