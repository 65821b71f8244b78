//! The cloth GNN (HOOD postcvpr): graph invariants, feature values, normalisers, schedule
//! parsing, gradients, weight round trips and a short rollout through the CLI. Tiny sizes.

#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use glam::{DVec3, Vec3};
use pica::cloth::Material;
use pica::cloth::garment::Garment;
use pica::cloth::gnn::hood::{from_hood_state_dict, infer_hood_config, to_hood_state_dict};
use pica::cloth::gnn::normalizer::Normalizer;
use pica::cloth::gnn::schedule::HOOD_POSTCVPR_ARCHITECTURE;
use pica::cloth::gnn::{
    BodyEdges, ClothGnn, ClothGraph, EdgeKey, GnnConfig, LevelChange, MaterialInputs, NodeType,
    Normalizers, Schedule, StepState, build_features, tensor_rows, triangles_to_edges,
};
use pica::cloth::scene::pinned_square;
use std::collections::BTreeSet;
use std::path::Path;

fn garment_of(rest: &[DVec3], faces: &[[usize; 3]]) -> Garment {
    Garment::from_f64(
        rest.to_vec(),
        faces.iter().map(|f| f.map(|v| v as u32)).collect(),
    )
    .unwrap()
}

/// A flat body "plate" of `n × n` vertices spanning `size` at height `y`, normals up.
fn plate(n: usize, size: f32, y: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let s = |k: usize| -0.5 * size + size * k as f32 / (n - 1) as f32;
            p.push(Vec3::new(s(i), y, s(j)));
        }
    }
    let mut f = Vec::new();
    let id = |i: usize, j: usize| (j * n + i) as u32;
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            f.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
            f.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
        }
    }
    (p, f)
}

/// Normalisers with mean 0 and std 1 in every column (count 1, Σx = 0, Σx² = 1).
fn identity_normalizers() -> Normalizers {
    let unit = |c: usize| Normalizer {
        acc_count: 1.0,
        num_accumulations: 1.0,
        acc_sum: vec![0.0; c],
        acc_sum_squared: vec![1.0; c],
    };
    Normalizers {
        output: unit(3),
        node: unit(21),
        mesh_edge: unit(9),
        world_edge: unit(9),
    }
}

#[test]
fn triangles_to_edges_matches_hood_order() {
    // HOOD: unique (max, min) pairs sorted, then senders [max…, min…], receivers [min…, max…].
    let e = triangles_to_edges(&[[0, 1, 2], [0, 2, 3]]);
    assert_eq!(e.senders, vec![1, 2, 2, 3, 3, 0, 0, 1, 0, 2]);
    assert_eq!(e.receivers, vec![0, 0, 1, 0, 2, 1, 2, 2, 3, 3]);
}

#[test]
fn graph_edges_are_symmetric_and_levels_consistent() {
    let s = pinned_square(8, 0.4, 0.0);
    let g = garment_of(&s.rest, &s.faces);
    let graph = ClothGraph::new(&g, &s.pinned, 3).unwrap();
    let n = s.rest.len();
    // Undirected mesh edges of a (cells × cells) union-jack grid: 2c(c+1) + c².
    let c = 8;
    assert_eq!(graph.mesh_edges.len(), 2 * (2 * c * (c + 1) + c * c));
    let directed = |e: &pica::cloth::gnn::EdgeSet| -> BTreeSet<(u32, u32)> {
        e.senders
            .iter()
            .copied()
            .zip(e.receivers.iter().copied())
            .collect()
    };
    for set in std::iter::once(&graph.mesh_edges).chain(&graph.coarse_edges) {
        let d = directed(set);
        assert_eq!(d.len(), set.len(), "no duplicate directed edges");
        assert!(d.iter().all(|&(a, b)| a != b && d.contains(&(b, a))));
    }
    assert_eq!(graph.coarse_edges.len(), 3);
    // Level 0 keeps the even-BFS-distance nodes (fewer than all); each deeper level's nodes
    // are among the previous level's.
    let mask = |k: usize| graph.coarse_edges[k].node_mask(n);
    let count = |k: usize| mask(k).iter().filter(|&&m| m).count();
    assert!(
        count(0) > 0 && count(0) < n,
        "level 0 touches {} of {n}",
        count(0)
    );
    for k in 1..3 {
        let (a, b) = (mask(k - 1), mask(k));
        assert!(
            (0..n).all(|v| !b[v] || a[v]),
            "level {k} leaves level {}",
            k - 1
        );
    }
    for v in 0..n {
        let deepest = (0..3)
            .filter(|&k| graph.coarse_edges[k].node_mask(n)[v])
            .map(|k| k + 1)
            .max()
            .unwrap_or(0);
        assert_eq!(graph.vertex_level[v] as usize, deepest, "vertex {v}");
    }
    for v in 0..n {
        let want = if s.pinned.contains(&v) {
            NodeType::Handle
        } else {
            NodeType::Normal
        };
        assert_eq!(graph.node_type[v], want);
    }
}

#[test]
fn non_manifold_garment_is_refused() {
    // Three triangles on one edge.
    let rest = vec![
        DVec3::ZERO,
        DVec3::X,
        DVec3::Y,
        DVec3::Z,
        DVec3::new(1.0, 1.0, 1.0),
    ];
    let faces = [[0, 1, 2], [0, 1, 3], [0, 1, 4]];
    let g = garment_of(&rest, &faces);
    let err = ClothGraph::new(&g, &[], 1).unwrap_err().to_string();
    assert!(err.contains("manifold") && err.contains("(0, 1)"), "{err}");
}

#[test]
fn body_edges_are_nearest_within_radius_and_follow_the_body() {
    let (body, _) = plate(6, 0.3, 0.0);
    let cloth: Vec<Vec3> = (0..40)
        .map(|i| {
            let t = i as f32 * 0.37;
            Vec3::new(
                0.15 * t.sin(),
                0.002 + 0.001 * i as f32,
                0.15 * (1.3 * t).cos(),
            )
        })
        .collect();
    let types = vec![NodeType::Obstacle; body.len()];
    let r = 0.03;
    let check = |body: &[Vec3], types: &[NodeType], e: &BodyEdges| {
        let mut has = vec![false; cloth.len()];
        for (&c, &b) in e.cloth.iter().zip(&e.body) {
            has[c as usize] = true;
            let d = cloth[c as usize].distance(body[b as usize]);
            assert!(d <= r, "edge {c}→{b} is {d} m long");
            let best = body
                .iter()
                .map(|p| p.distance(cloth[c as usize]))
                .fold(f32::INFINITY, f32::min);
            assert!(
                (d - best).abs() < 1e-7,
                "edge {c}→{b} is not to the nearest vertex"
            );
            assert_ne!(types[b as usize], NodeType::ObstacleOmit);
        }
        for (c, h) in has.iter().enumerate() {
            if !h {
                let (best, bi) = body
                    .iter()
                    .enumerate()
                    .map(|(i, p)| (p.distance(cloth[c]), i))
                    .fold((f32::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a });
                assert!(
                    best > r || types[bi] == NodeType::ObstacleOmit,
                    "cloth {c} has no edge but a body vertex at {best} m"
                );
            }
        }
        // Cloth endpoints ascending, one edge per cloth vertex at most.
        assert!(e.cloth.windows(2).all(|w| w[0] < w[1]));
    };
    let e0 = BodyEdges::nearest(&cloth, &body, &types, r).unwrap();
    assert!(e0.len() > 3 && e0.len() < cloth.len(), "{} edges", e0.len());
    check(&body, &types, &e0);
    // The body moves: the edges are recomputed from its new positions.
    let moved: Vec<Vec3> = body
        .iter()
        .map(|p| *p + Vec3::new(0.03, 0.0, 0.0))
        .collect();
    let e1 = BodyEdges::nearest(&cloth, &moved, &types, r).unwrap();
    check(&moved, &types, &e1);
    assert_ne!(e0, e1);
    // Omitted body vertices get no edges.
    let mut omit = types.clone();
    for &b in &e0.body {
        omit[b as usize] = NodeType::ObstacleOmit;
    }
    let e2 = BodyEdges::nearest(&cloth, &body, &omit, r).unwrap();
    check(&body, &omit, &e2);
    assert!(e2.body.iter().all(|b| !e0.body.contains(b)));
}

#[test]
fn features_match_hand_computed_values() {
    // A 10 cm quad in the xz-plane, its first vertex pinned, over a 3-vertex body.
    let rest = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(0.1, 0.0, 0.0),
        DVec3::new(0.1, 0.0, 0.1),
        DVec3::new(0.0, 0.0, 0.1),
    ];
    let faces = [[0, 1, 2], [0, 2, 3]];
    let g = garment_of(&rest, &faces);
    let graph = ClothGraph::new(&g, &[0], 1).unwrap();
    let lift = Vec3::new(0.0, 0.01, 0.0);
    let pos: Vec<Vec3> = rest.iter().map(|p| p.as_vec3() + lift).collect();
    let prev: Vec<Vec3> = pos
        .iter()
        .map(|p| *p - Vec3::new(0.001, 0.0, 0.0))
        .collect();
    let mut target = pos.clone();
    target[0] += Vec3::new(0.0, 0.005, 0.0);
    let velocity: Vec<Vec3> = (0..4)
        .map(|i| Vec3::new(0.0, -0.001 * i as f32, 0.0))
        .collect();
    let body_pos = vec![
        Vec3::new(0.1, -0.005, 0.1),
        Vec3::new(0.5, 0.0, 0.5),
        Vec3::new(0.5, 0.0, 0.6),
    ];
    let body_prev: Vec<Vec3> = body_pos.iter().map(|p| *p - Vec3::Y * 0.002).collect();
    let body_next: Vec<Vec3> = body_pos.iter().map(|p| *p + Vec3::Y * 0.003).collect();
    let body_faces = [[0u32, 1, 2]];
    let body_type = vec![NodeType::Obstacle; 3];
    let material = Material::default();
    let dt = 1.0 / 30.0;
    let state = StepState {
        cloth_prev: &prev,
        cloth_pos: &pos,
        cloth_target: &target,
        cloth_velocity: &velocity,
        body_prev: &body_prev,
        body_pos: &body_pos,
        body_next: &body_next,
        body_faces: &body_faces,
        body_type: &body_type,
        timestep: dt,
        material,
    };
    let mut norms = identity_normalizers();
    let f = build_features(&graph, &state, 0.03, &mut norms, false).unwrap();
    // Pinned vertex 0 moved to its target; prev ← its old position.
    assert_eq!(f.cloth_pos[0], target[0]);
    assert_eq!(f.cloth_prev[0], pos[0]);
    // Body edges: cloth 2 (at (0.1, 0.01, 0.1)) is 1.5 cm from body 0; the others farther
    // than 3 cm except cloth 1 and 3 (√(0.1² + 0.015²) > 3 cm: no).
    assert_eq!(f.body_edges.cloth, vec![2]);
    assert_eq!(f.body_edges.body, vec![0]);
    assert_eq!(f.active_body, vec![0]);
    assert_eq!(f.node_count(), 5);
    // Node 4 is body vertex 0: velocity pos − prev, type OBSTACLE, level 0, log m = −1, mats −1.
    assert_eq!(f.node_type, vec![3, 0, 0, 0, 1]);
    let bv = &f.node_velocity[12..15];
    assert!((bv[1] - 0.002).abs() < 1e-7 && bv[0] == 0.0 && bv[2] == 0.0);
    assert_eq!(&f.node_time_mass[8..10], &[dt, -1.0]);
    assert_eq!(&f.node_material[12..15], &[-1.0, -1.0, -1.0]);
    // Cloth masses: density × (adjacent rest area)/3; vertices 0 and 2 touch both triangles.
    let tri = 0.5 * 0.1 * 0.1;
    for (v, faces_at) in [(0, 2.0), (1, 1.0), (2, 2.0), (3, 1.0)] {
        let m = material.density as f64 * faces_at * tri / 3.0;
        let got = f.node_time_mass[2 * v + 1] as f64;
        assert!(
            (got - m.ln()).abs() < 1e-5,
            "vertex {v}: log m {got} vs {}",
            m.ln()
        );
        assert_eq!(f.node_time_mass[2 * v], dt);
    }
    // Normals of the (lifted, pinned vertex raised) quad: HOOD's normal of face [0,1,2] wound
    // this way points to −y; vertex 3 only touches face [0,2,3].
    for v in 1..4 {
        let n = Vec3::from_slice(&f.node_normals[3 * v..3 * v + 3]);
        assert!(
            (n.length() - 1.0).abs() < 1e-5 && n.y < -0.9,
            "vertex {v}: {n:?}"
        );
    }
    // Mesh edge features: [x_s − x_r, |·|, X_s − X_r, |·|, Δt, bend, mu, lambda] per edge.
    let mat = MaterialInputs::new(&material).columns();
    for (k, (&s, &r)) in f
        .mesh
        .edges
        .senders
        .iter()
        .zip(&f.mesh.edges.receivers)
        .enumerate()
    {
        let (s, r) = (s as usize, r as usize);
        let d = f.cloth_pos[s] - f.cloth_pos[r];
        let dr = (rest[s] - rest[r]).as_vec3();
        let want = [
            d.x,
            d.y,
            d.z,
            d.length(),
            dr.x,
            dr.y,
            dr.z,
            dr.length(),
            dt,
            mat[0],
            mat[1],
            mat[2],
        ];
        let got = &f.mesh.features[12 * k..12 * k + 12];
        for (a, b) in got.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "edge {k}: {got:?} vs {want:?}");
        }
    }
    // Body edges: direct (cloth 2 → body node 4) then inverse (4 → 2), vectors negated.
    assert_eq!(f.world.edges.senders, vec![2, 4]);
    assert_eq!(f.world.edges.receivers, vec![4, 2]);
    let x = f.cloth_pos[2];
    let (d, dn) = (x - body_pos[0], x - body_next[0]);
    let direct = [d.x, d.y, d.z, d.length(), dn.x, dn.y, dn.z, dn.length(), dt];
    for (a, b) in f.world.features[..9].iter().zip(direct) {
        assert!((a - b).abs() < 1e-6);
    }
    for (i, (a, b)) in f.world.features[9..].iter().zip(direct).enumerate() {
        let want = if matches!(i, 3 | 7 | 8) { b } else { -b };
        assert!((a - want).abs() < 1e-6);
    }
}

#[test]
fn material_inputs_span_hood_ranges() {
    let lo = Material::from_array([0.1, 15909.0, 3_535.414_4, 6.370_782e-8]).unwrap();
    let hi = Material::from_array([0.1, 63636.0, 93333.734, 1.313_974e-3]).unwrap();
    let (a, b) = (MaterialInputs::new(&lo), MaterialInputs::new(&hi));
    for v in [a.bending, a.lame_mu, a.lame_lambda] {
        assert!(v.abs() < 1e-5, "{v}");
    }
    for v in [b.bending, b.lame_mu, b.lame_lambda] {
        assert!((v - 1.0).abs() < 1e-5, "{v}");
    }
    // Log-scaled μ and k: the geometric mean maps to ½; linear λ: the arithmetic mean.
    let mid = Material::from_array([
        0.1,
        (15909.0f64 * 63636.0).sqrt() as f32,
        ((3535.414406069427 + 93333.73508005822) / 2.0) as f32,
        (6.370782056371576e-08f64 * 0.0013139737991266374).sqrt() as f32,
    ])
    .unwrap();
    let m = MaterialInputs::new(&mid);
    for v in [m.bending, m.lame_mu, m.lame_lambda] {
        assert!((v - 0.5).abs() < 1e-5, "{v}");
    }
}

#[test]
fn normalizer_statistics_are_cumulative() {
    let mut n = Normalizer::new(2);
    // Before any data: mean 0, std ε.
    assert_eq!(n.mean(), vec![0.0, 0.0]);
    assert_eq!(n.std(), vec![1e-8, 1e-8]);
    let a = [1.0f32, 10.0, 3.0, 10.0];
    let b = [5.0f32, 10.0];
    let mut x = a;
    n.apply(&mut x, true);
    let mut y = b;
    n.apply(&mut y, true);
    assert_eq!(n.acc_count, 3.0);
    assert_eq!(n.num_accumulations, 2.0);
    // Column 0: {1, 3, 5}: mean 3, population std √(8/3); column 1 constant: std ε.
    let (m, s) = (n.mean(), n.std());
    assert!((m[0] - 3.0).abs() < 1e-6 && (m[1] - 10.0).abs() < 1e-6);
    assert!((s[0] - (8.0f32 / 3.0).sqrt()).abs() < 1e-5);
    assert_eq!(s[1], 1e-8);
    // The second call normalised with the statistics including itself.
    assert!((y[0] - (5.0 - 3.0) / s[0]).abs() < 1e-5);
    // Frozen when not accumulating.
    let before = n.clone();
    let mut z = [100.0f32, -4.0];
    n.apply(&mut z, false);
    assert_eq!(n, before);
    assert!((z[0] - (100.0 - 3.0) / s[0]).abs() < 1e-3);
    // No more accumulation after 10⁶ calls.
    n.num_accumulations = 1e6;
    n.accumulate(&[7.0, 7.0]);
    assert_eq!(n.acc_count, 3.0);
}

#[test]
fn hood_schedule_parses() {
    let s = Schedule::parse(HOOD_POSTCVPR_ARCHITECTURE, 3).unwrap();
    assert_eq!(s.blocks.len(), 15);
    let lv: Vec<(usize, usize)> = s.blocks.iter().map(|b| (b.level, b.step)).collect();
    for (i, (l, st)) in lv.iter().enumerate() {
        assert_eq!((*l, *st), (i / 3, i % 3), "block {i}");
    }
    let changes: Vec<LevelChange> = s.blocks.iter().map(|b| b.change).collect();
    assert_eq!(changes[3], LevelChange::Down);
    assert_eq!(changes[6], LevelChange::Down);
    assert_eq!(changes[9], LevelChange::Up);
    assert_eq!(changes[12], LevelChange::Up);
    let inputs: Vec<usize> = s.blocks.iter().map(|b| b.node_inputs()).collect();
    assert_eq!(inputs, vec![4, 4, 4, 4, 4, 4, 3, 3, 3, 4, 4, 4, 4, 4, 4]);
    assert_eq!(
        s.blocks[0].sorted_keys(),
        vec![EdgeKey::Coarse(0), EdgeKey::Mesh, EdgeKey::World]
    );
    assert_eq!(s.radius_in_fine_edges(), 48);
    assert!(!s.uses_coarse(2) && s.uses_coarse(1));
    for (bad, why) in [
        ("", "empty"),
        ("f,c3", "3 coarse levels"),
        ("f,x", "\"x\""),
        ("d:f|f", "first block"),
        ("f|u:f", "without an earlier"),
        ("f,f", "twice"),
        ("f||c0", "edge set \"\""),
        ("f|q:c0", "level change"),
    ] {
        let e = Schedule::parse(bad, 3).unwrap_err().to_string();
        assert!(e.contains(why), "{bad:?}: {e}");
    }
}

#[test]
fn config_errors_name_the_key() {
    let text = "[model]\nlatent_size = 16\narchitecture = \"f,c7\"\n";
    let e = pica::config::parse_config::<pica::cloth::gnn::GnnFileConfig>(
        Path::new("gnn.toml"),
        text,
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("gnn.toml") && e.contains("model.architecture"),
        "{e}"
    );
    let e = pica::config::parse_config::<pica::cloth::gnn::GnnFileConfig>(
        Path::new("gnn.toml"),
        "[model]\nwidth = 3\n",
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("width"), "{e}");
    for f in ["configs/gnn.toml", "configs/gnn-cpu.toml"] {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(f);
        let c: pica::cloth::gnn::GnnFileConfig = pica::config::load_config(&p, &[]).unwrap();
        assert_eq!(c.model.schedule().unwrap().blocks.len(), 15);
    }
    let hood: pica::cloth::gnn::GnnFileConfig = pica::config::load_config(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/gnn.toml"),
        &[],
    )
    .unwrap();
    assert_eq!(hood.model, GnnConfig::hood_postcvpr());
}

/// A tiny scene: a pinned 6×6-cell square 1 cm above a plate body that rises slowly.
struct Tiny {
    graph: ClothGraph,
    cloth: Vec<Vec3>,
    body: Vec<Vec<Vec3>>,
    body_faces: Vec<[u32; 3]>,
}

fn tiny() -> Tiny {
    let s = pinned_square(6, 0.2, 0.01);
    let g = garment_of(&s.rest, &s.faces);
    let graph = ClothGraph::new(&g, &s.pinned, 3).unwrap();
    let (plate_p, plate_f) = plate(7, 0.24, 0.0);
    let body = (0..4)
        .map(|t| {
            plate_p
                .iter()
                .map(|p| *p + Vec3::Y * (0.001 * t as f32))
                .collect()
        })
        .collect();
    Tiny {
        graph,
        cloth: s.rest.iter().map(|p| p.as_vec3()).collect(),
        body,
        body_faces: plate_f,
    }
}

/// An untrained model of `config` with identity normalisers (every extension test's start).
fn identity_model(config: GnnConfig, device: &burn::tensor::Device) -> ClothGnn {
    let mut gnn = ClothGnn::new(config, device).unwrap();
    gnn.normalizers = identity_normalizers();
    gnn
}

fn tiny_config(width: usize) -> GnnConfig {
    GnnConfig {
        latent_size: width,
        seed: 7,
        ..GnnConfig::hood_postcvpr()
    }
}

/// Runs one step on frame `t` of the tiny scene (cloth displaced by `shift` so states differ).
fn step_state<'a>(
    t: &'a Tiny,
    pos: &'a [Vec3],
    vel: &'a [Vec3],
    types: &'a [NodeType],
    frame: usize,
) -> StepState<'a> {
    StepState {
        cloth_prev: pos,
        cloth_pos: pos,
        cloth_target: pos,
        cloth_velocity: vel,
        body_prev: &t.body[frame],
        body_pos: &t.body[frame + 1],
        body_next: &t.body[frame + 2],
        body_faces: &t.body_faces,
        body_type: types,
        timestep: 1.0 / 30.0,
        material: Material::default(),
    }
}

/// A model whose normalisers have seen a few states of the tiny scene.
fn warmed(t: &Tiny, width: usize, device: &burn::tensor::Device) -> ClothGnn {
    let mut gnn = ClothGnn::new(tiny_config(width), device).unwrap();
    let types = vec![NodeType::Obstacle; t.body[0].len()];
    for k in 0..3 {
        let pos: Vec<Vec3> = t
            .cloth
            .iter()
            .enumerate()
            .map(|(i, p)| *p + Vec3::new(0.0, 0.002 * ((i * 7 + k) % 5) as f32, 0.0))
            .collect();
        let vel: Vec<Vec3> = (0..pos.len())
            .map(|i| Vec3::new(0.001 * ((i + k) % 3) as f32, -0.002, 0.0))
            .collect();
        gnn.step_accumulating(&t.graph, &step_state(t, &pos, &vel, &types, k % 2))
            .unwrap();
    }
    // Output statistics from LBS-free targets are zero; give them a unit scale.
    gnn.normalizers.output = Normalizer {
        acc_count: 1.0,
        num_accumulations: 1.0,
        acc_sum: vec![0.0; 3],
        acc_sum_squared: vec![1e-6; 3],
    };
    gnn
}

fn host(t: burn::tensor::Tensor<2>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

#[test]
fn normalisers_accumulate_in_hood_order() {
    let t = tiny();
    let device = burn::tensor::Device::ndarray();
    let gnn = warmed(&t, 8, &device);
    let nm = &gnn.normalizers;
    // Mesh edges: 3 steps × (mesh + 3 coarse levels) calls; body edges and nodes: 3 calls.
    assert_eq!(nm.mesh_edge.num_accumulations, 12.0);
    assert_eq!(nm.world_edge.num_accumulations, 3.0);
    assert_eq!(nm.node.num_accumulations, 3.0);
    let per_step: usize = std::iter::once(&t.graph.mesh_edges)
        .chain(&t.graph.coarse_edges)
        .map(|e| e.len())
        .sum();
    assert_eq!(nm.mesh_edge.acc_count as usize, 3 * per_step);
    // Δt column of the mesh edges: every row 1/30, so mean 1/30 and std ε-clamped tiny.
    assert!((nm.mesh_edge.mean()[8] - 1.0 / 30.0).abs() < 1e-6);
    assert!(nm.mesh_edge.std()[8] < 1e-3);
}

#[test]
fn weights_round_trip_through_hood_state_dict_and_bpk() {
    let t = tiny();
    let device = burn::tensor::Device::ndarray();
    let gnn = warmed(&t, 8, &device);
    let types = vec![NodeType::Obstacle; t.body[0].len()];
    let vel = vec![Vec3::new(0.0, -0.001, 0.0); t.cloth.len()];
    let state = step_state(&t, &t.cloth, &vel, &types, 0);
    let a = host(gnn.step(&t.graph, &state).unwrap().acceleration);
    assert!(a.iter().all(|v| v.is_finite()) && a.iter().any(|v| *v != 0.0));

    let sd = to_hood_state_dict(&gnn).unwrap();
    assert!(sd.contains_key(
        "model._learned_model.levels.4.2.edge_processor_dict.mesh_edge.0.layers.4.weight"
    ));
    assert_eq!(
        sd["model._learned_model.levels.2.0.node_processor_dict.node.0.layers.0.weight"].shape,
        vec![8, 24]
    );
    assert_eq!(
        sd["model._learned_model.node_encoder.0.layers.0.weight"].shape,
        vec![8, 24]
    );
    let inferred = infer_hood_config(&sd, Path::new("<sd>")).unwrap();
    assert_eq!(
        (
            inferred.latent_size,
            inferred.mlp_hidden_layers,
            inferred.coarse_levels
        ),
        (8, 2, 3)
    );
    let back = from_hood_state_dict(&sd, tiny_config(8), Path::new("<sd>"), &device).unwrap();
    assert_eq!(back.normalizers, gnn.normalizers);
    let b = host(back.step(&t.graph, &state).unwrap().acceleration);
    assert_eq!(a, b, "HOOD state dict round trip changes the outputs");

    let dir = std::env::temp_dir().join(format!("pica-gnn-rt-{}", std::process::id()));
    let path = dir.join("m.bpk");
    gnn.save(&path).unwrap();
    let loaded = ClothGnn::load(&path, &device).unwrap();
    assert_eq!(loaded.config(), gnn.config());
    let c = host(loaded.step(&t.graph, &state).unwrap().acceleration);
    assert_eq!(a, c, ".bpk round trip changes the outputs");
    std::fs::remove_dir_all(&dir).ok();

    // A missing key and a mis-shaped key are errors naming the key and the expected shape.
    let key = "model._learned_model.levels.1.0.edge_processor_dict.coarse_edge1.1.bias";
    let mut missing = sd.clone();
    missing.remove(key);
    let e = from_hood_state_dict(&missing, tiny_config(8), Path::new("w.pth"), &device)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("w.pth") && e.contains(key) && e.contains("[8]"),
        "{e}"
    );
    let mut bad = sd.clone();
    let k = "model._learned_model.decoder.layers.4.weight";
    bad.get_mut(k).unwrap().shape = vec![4, 6];
    let e = from_hood_state_dict(&bad, tiny_config(8), Path::new("w.pth"), &device)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(k) && e.contains("[3, 8]") && e.contains("[4, 6]"),
        "{e}"
    );
    // A checkpoint of another width does not load into this config.
    let e = from_hood_state_dict(&sd, tiny_config(16), Path::new("w.pth"), &device)
        .unwrap_err()
        .to_string();
    assert!(e.contains("[16, 24]"), "{e}");
}

#[test]
fn gradient_matches_finite_differences() {
    let t = tiny();
    let plain = burn::tensor::Device::ndarray();
    let gnn = warmed(&t, 6, &plain);
    let sd = to_hood_state_dict(&gnn).unwrap();
    let types = vec![NodeType::Obstacle; t.body[0].len()];
    let vel = vec![Vec3::new(0.0005, -0.001, 0.0); t.cloth.len()];
    let state = step_state(&t, &t.cloth, &vel, &types, 0);
    let n = t.cloth.len();
    let weights: Vec<f32> = (0..3 * n)
        .map(|i| ((i * 37 % 11) as f32 - 5.0) / 5.0)
        .collect();
    let ad = burn::tensor::Device::ndarray().autodiff();
    let loss_of = |g: &ClothGnn, device: &burn::tensor::Device| {
        let out = g.step(&t.graph, &state).unwrap();
        let w = burn::tensor::Tensor::<2>::from_data(
            burn::tensor::TensorData::new(weights.clone(), [n, 3]),
            device,
        );
        // Accelerations in units of the output std (1e-3).
        (out.acceleration * w).sum() * 1e3
    };
    let model = from_hood_state_dict(&sd, tiny_config(6), Path::new("<sd>"), &ad).unwrap();
    let grads = loss_of(&model, &ad).backward();
    let g: Vec<f32> = model.network.node_encoder.layers[0]
        .weight
        .val()
        .grad(&grads)
        .expect("gradient reaches the node encoder")
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    // Our weight is [in, out] = [24, 6]; HOOD's [out, in].
    let (i, gi) = g
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .unwrap();
    assert!(gi.abs() > 1e-2, "gradient vanishes: {gi}");
    let (r, c) = (i / 6, i % 6);
    let key = "model._learned_model.node_encoder.0.layers.0.weight";
    let at = |h: f32| -> f64 {
        let mut s = sd.clone();
        s.get_mut(key).unwrap().data[c * 24 + r] += h;
        let m = from_hood_state_dict(&s, tiny_config(6), Path::new("<sd>"), &plain).unwrap();
        loss_of(&m, &plain).into_scalar::<f32>() as f64
    };
    let h = 2e-3;
    let fd = (at(h) - at(-h)) / (2.0 * h as f64);
    let rel = (fd - gi as f64).abs() / (gi.abs() as f64);
    assert!(
        rel < 2e-2,
        "autodiff {gi} vs finite differences {fd} (rel {rel})"
    );
}

#[test]
fn rollout_through_the_cli_stays_finite() {
    use pica::cloth::sequence::{ClothSequence, write_obj};
    let dir = std::env::temp_dir().join(format!("pica-gnn-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let t = tiny();
    let device = burn::tensor::Device::ndarray();
    let gnn = warmed(&t, 8, &device);
    let model = dir.join("model.bpk");
    gnn.save(&model).unwrap();
    let s = pinned_square(6, 0.2, 0.01);
    write_obj(&dir.join("garment.obj"), &s.rest, &s.faces).unwrap();
    let frames: Vec<Vec<DVec3>> = t
        .body
        .iter()
        .map(|f| f.iter().map(|p| p.as_dvec3()).collect())
        .collect();
    let faces: Vec<[usize; 3]> = t.body_faces.iter().map(|f| f.map(|v| v as usize)).collect();
    ClothSequence {
        faces,
        frames,
        material: Default::default(),
        fps: 30.0,
        body: None,
        pinned: vec![],
    }
    .save_npz(&dir.join("motion.npz"))
    .unwrap();
    let out = dir.join("out");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(["cloth", "simulate", "--garment"])
        .arg(dir.join("garment.obj"))
        .arg("--body-motion")
        .arg(dir.join("motion.npz"))
        .args(["--pin", "0,6,42,48", "--driver", "gnn", "--gnn"])
        .arg(&model)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let seq = ClothSequence::load_npz(&out.join("sequence.npz")).unwrap();
    assert_eq!(seq.frame_count(), 4);
    assert!(seq.frames.iter().flatten().all(|p| p.is_finite()));
    // The cloth moved (the warm start and three steps), pinned vertices followed their pins.
    assert!(
        seq.frames[3]
            .iter()
            .zip(&s.rest)
            .any(|(a, b)| a.distance(*b) > 1e-6)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["driver"], "gnn");
    assert!((report["start"]["timestep"].as_f64().unwrap() - 1.0 / 3.0).abs() < 1e-9);
    assert_eq!(report["frames"].as_array().unwrap().len(), 3);
    // `pica cloth eval` scores it like a solver sequence.
    let eval = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(["cloth", "eval"])
        .arg(out.join("sequence.npz"))
        .output()
        .unwrap();
    assert!(
        eval.status.success(),
        "{}",
        String::from_utf8_lossy(&eval.stderr)
    );

    // Without --gnn the shipped model drives the cloth (it must load and stay finite).
    let shipped = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args([
            "cloth", "simulate", "--scene", "square", "--driver", "gnn", "--frames", "3", "--out",
        ])
        .arg(dir.join("shipped"))
        .output()
        .unwrap();
    assert!(
        shipped.status.success(),
        "the shipped model: {}",
        String::from_utf8_lossy(&shipped.stderr)
    );
    // Bad inputs: a missing model, a non-manifold garment.
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args([
            "cloth", "simulate", "--scene", "square", "--driver", "gnn", "--out",
        ])
        .arg(&out)
        .arg("--gnn")
        .arg(dir.join("missing.bpk"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("missing.bpk"));
    std::fs::write(
        dir.join("fan.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 1 1 1\nf 1 2 3\nf 1 2 4\nf 1 2 5\n",
    )
    .unwrap();
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(["cloth", "simulate", "--garment"])
        .arg(dir.join("fan.obj"))
        .args(["--frames", "2", "--driver", "gnn", "--gnn"])
        .arg(&model)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let msg = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && msg.contains("manifold"), "{msg}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn gnn_step_integrates_like_hood() {
    // x' = x + v + a for free vertices, pinned ones at their target with velocity 0.
    let t = tiny();
    let device = burn::tensor::Device::ndarray();
    let gnn = warmed(&t, 8, &device);
    let types = vec![NodeType::Obstacle; t.body[0].len()];
    let vel: Vec<Vec3> = (0..t.cloth.len())
        .map(|i| Vec3::new(0.0, -0.001 * (i % 3) as f32, 0.0))
        .collect();
    let mut target = t.cloth.clone();
    for (v, p) in target.iter_mut().enumerate() {
        if t.graph.is_pinned(v) {
            *p += Vec3::new(0.004, 0.0, 0.0);
        }
    }
    let state = StepState {
        cloth_target: &target,
        ..step_state(&t, &t.cloth, &vel, &types, 0)
    };
    let out = gnn.step(&t.graph, &state).unwrap();
    let a = tensor_rows(out.acceleration).unwrap();
    let x = tensor_rows(out.positions).unwrap();
    let v = tensor_rows(out.velocity).unwrap();
    for i in 0..t.cloth.len() {
        if t.graph.is_pinned(i) {
            assert_eq!(x[i], target[i]);
            assert_eq!(v[i], Vec3::ZERO);
        } else {
            assert!((x[i] - (t.cloth[i] + vel[i] + a[i])).length() < 1e-6);
            assert!((v[i] - (vel[i] + a[i])).length() < 1e-7);
        }
    }
}

/// `[model] global_node` (pica's extension): in a one-block schedule on fine edges, a free
/// vertex's velocity reaches a vertex four mesh hops away only through the global node; the
/// global MLP gets gradients; the `.bpk` round trip keeps its outputs; HOOD export refuses it.
#[test]
fn global_node_reaches_the_whole_garment_in_one_block() {
    let t = tiny();
    let device = burn::tensor::Device::ndarray();
    // The body 1 m below the cloth: no body edges, so mesh edges are the only local path.
    let far: Vec<Vec3> = t.body[0].iter().map(|p| *p - Vec3::Y).collect();
    let types = vec![NodeType::Obstacle; far.len()];
    let n = t.cloth.len();
    // Grid vertices (1, 1) and (5, 5) of the 7 × 7 square: free, and four mesh hops apart.
    let (a, b) = (7 + 1, 5 * 7 + 5);
    assert!(!t.graph.is_pinned(a) && !t.graph.is_pinned(b));
    let model = |global: bool, device: &burn::tensor::Device| {
        let config = GnnConfig {
            architecture: "f".into(),
            global_node: global,
            ..tiny_config(8)
        };
        identity_model(config, device)
    };
    let run = |gnn: &ClothGnn, vel: &[Vec3]| {
        let s = StepState {
            cloth_prev: &t.cloth,
            cloth_pos: &t.cloth,
            cloth_target: &t.cloth,
            cloth_velocity: vel,
            body_prev: &far,
            body_pos: &far,
            body_next: &far,
            body_faces: &t.body_faces,
            body_type: &types,
            timestep: 1.0 / 30.0,
            material: Material::default(),
        };
        gnn.step(&t.graph, &s).unwrap()
    };
    let still = vec![Vec3::ZERO; n];
    let mut kicked = still.clone();
    kicked[a] = Vec3::new(0.0, -0.05, 0.0);
    for global in [false, true] {
        let gnn = model(global, &device);
        assert!(run(&gnn, &still).features.body_edges.cloth.is_empty());
        let x = host(run(&gnn, &still).acceleration);
        let y = host(run(&gnn, &kicked).acceleration);
        let moved = |v: usize| (0..3).any(|k| x[3 * v + k] != y[3 * v + k]);
        assert!(
            moved(a),
            "global_node {global}: the kicked vertex's own output is unchanged"
        );
        assert_eq!(
            moved(b),
            global,
            "global_node {global}: the far vertex {} the kick",
            if moved(b) { "sees" } else { "does not see" }
        );
    }

    let gnn = model(true, &device);
    let ad = burn::tensor::Device::ndarray().autodiff();
    let trained = model(true, &ad);
    let grads = run(&trained, &kicked).acceleration.sum().backward();
    let g = host(
        trained.network.blocks[0]
            .global_mlp
            .as_ref()
            .unwrap()
            .layers[0]
            .weight
            .val()
            .grad(&grads)
            .expect("the global MLP gets a gradient"),
    );
    assert!(g.iter().any(|v| *v != 0.0) && g.iter().all(|v| v.is_finite()));

    let dir = std::env::temp_dir().join(format!("pica-gnn-global-{}", std::process::id()));
    let path = dir.join("m.bpk");
    gnn.save(&path).unwrap();
    let loaded = ClothGnn::load(&path, &device).unwrap();
    assert!(loaded.config().global_node);
    assert_eq!(
        host(run(&gnn, &kicked).acceleration),
        host(run(&loaded, &kicked).acceleration),
        ".bpk round trip changes a global-node model's outputs"
    );
    std::fs::remove_dir_all(&dir).ok();
    let e = to_hood_state_dict(&gnn).unwrap_err().to_string();
    assert!(e.contains("global_node"), "{e}");
}

/// `[model] pin_velocity` (pica's extension): a pinned node's velocity feature is its motion over
/// the step, `target − pos`; free nodes keep the given velocity; HOOD's features (off) keep the
/// given velocity everywhere; HOOD export refuses the extension.
#[test]
fn pin_velocity_feeds_the_pins_motion() {
    let t = tiny();
    let device = burn::tensor::Device::ndarray();
    let types = vec![NodeType::Obstacle; t.body[0].len()];
    let n = t.cloth.len();
    let lift = Vec3::new(0.001, 0.004, -0.002);
    let target: Vec<Vec3> = t.cloth.iter().map(|p| *p + lift).collect();
    let vel: Vec<Vec3> = (0..n)
        .map(|i| Vec3::new(0.0, -0.001 * (i % 3) as f32, 0.0005))
        .collect();
    let pinned: Vec<usize> = (0..n).filter(|&v| t.graph.is_pinned(v)).collect();
    assert!(!pinned.is_empty() && pinned.len() < n);
    for on in [false, true] {
        let gnn = identity_model(
            GnnConfig {
                pin_velocity: on,
                ..tiny_config(8)
            },
            &device,
        );
        let mut state = step_state(&t, &t.cloth, &vel, &types, 0);
        state.cloth_target = &target;
        let f = gnn.step(&t.graph, &state).unwrap().features;
        for (v, given) in vel.iter().enumerate() {
            let got = Vec3::from_slice(&f.node_velocity[3 * v..3 * v + 3]);
            let want = if on && t.graph.is_pinned(v) {
                lift
            } else {
                *given
            };
            assert!(
                (got - want).length() < 1e-7,
                "pin_velocity {on}, vertex {v}: {got} against {want}"
            );
        }
        if on {
            let e = to_hood_state_dict(&gnn).unwrap_err().to_string();
            assert!(e.contains("pin_velocity"), "{e}");
        }
    }
}

/// `[model] physical_acceleration` (pica's extension): with the same weights, features and
/// normalisers, the step's second difference is HOOD's times Δt² (the output is in m/s²), and
/// the output normaliser accumulates the target second differences divided by Δt².
#[test]
fn physical_acceleration_scales_the_output_by_the_timestep_squared() {
    let t = tiny();
    let device = burn::tensor::Device::ndarray();
    let types = vec![NodeType::Obstacle; t.body[0].len()];
    let vel = vec![Vec3::new(0.0005, -0.001, 0.0); t.cloth.len()];
    let hood = warmed(&t, 8, &device);
    let mut physical = ClothGnn::new(
        GnnConfig {
            physical_acceleration: true,
            ..tiny_config(8)
        },
        &device,
    )
    .unwrap();
    physical.normalizers = hood.normalizers.clone();
    assert_eq!(
        physical.config().extensions(),
        vec!["physical_acceleration"]
    );
    for dt in [1.0f32 / 30.0, 1.0 / 3.0] {
        let mut state = step_state(&t, &t.cloth, &vel, &types, 0);
        state.timestep = dt;
        let a = host(hood.step(&t.graph, &state).unwrap().acceleration);
        let b = host(physical.step(&t.graph, &state).unwrap().acceleration);
        let scaled: Vec<f32> = a.iter().map(|x| x * dt * dt).collect();
        assert_close_rel(&b, &scaled, 1e-5);
        assert!(
            a.iter().any(|x| x.abs() > 1e-6),
            "a zero output tests nothing"
        );

        let (mut h, mut p) = (hood.clone(), physical.clone());
        let target: Vec<Vec3> = t.cloth.iter().map(|q| *q + Vec3::Y * 0.003).collect();
        state.cloth_target = &target;
        let before = h.normalizers.output.clone();
        h.step_accumulating(&t.graph, &state).unwrap();
        p.step_accumulating(&t.graph, &state).unwrap();
        for k in 0..3 {
            let dh = (h.normalizers.output.acc_sum[k] - before.acc_sum[k]) as f64;
            let dp = (p.normalizers.output.acc_sum[k] - before.acc_sum[k]) as f64;
            let want = dh / (dt as f64 * dt as f64);
            assert!(
                (dp - want).abs() <= 1e-3 * want.abs().max(1e-6),
                "Δt {dt}, column {k}: accumulated {dp}, want {want}"
            );
        }
    }
    let e = to_hood_state_dict(&physical).unwrap_err().to_string();
    assert!(e.contains("physical_acceleration"), "{e}");
}

fn assert_close_rel(a: &[f32], b: &[f32], rel: f32) {
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= rel * y.abs().max(1e-9) + 1e-12,
            "element {i}: {x} against {y}"
        );
    }
}

/// `[model] settle_warm_start` in the driver: the first regular step is the network's step from
/// the warm-start result at rest (previous = current positions, velocity 0); without it the
/// warm step's predicted velocity is carried and the step differs.
#[test]
fn settle_warm_start_starts_the_driver_at_rest() {
    use pica::cloth::driver::ClothDriver;
    use pica::cloth::gnn::GnnDriver;
    let s = pinned_square(6, 0.2, 0.01);
    let mut out = Vec::new();
    for settle in [false, true] {
        let mut gnn = identity_model(
            GnnConfig {
                settle_warm_start: settle,
                ..tiny_config(8)
            },
            &burn::tensor::Device::ndarray(),
        );
        gnn.normalizers.output.acc_sum_squared = vec![1e-6; 3]; // outputs of about 1 mm
        let reference = gnn.clone();
        let mut d = GnnDriver::new(
            gnn,
            s.rest.clone(),
            &s.faces,
            s.pinned.clone(),
            Material::default(),
        )
        .unwrap();
        d.start(None, None).unwrap();
        let warm: Vec<Vec3> = d.positions().iter().map(|p| p.as_vec3()).collect();
        d.step(None, None).unwrap();
        let got: Vec<Vec3> = d.positions().iter().map(|p| p.as_vec3()).collect();
        let graph = ClothGraph::new(&garment_of(&s.rest, &s.faces), &s.pinned, 3).unwrap();
        let zero = vec![Vec3::ZERO; warm.len()];
        let at_rest = StepState {
            cloth_prev: &warm,
            cloth_pos: &warm,
            cloth_target: &warm,
            cloth_velocity: &zero,
            body_prev: &[],
            body_pos: &[],
            body_next: &[],
            body_faces: &[],
            body_type: &[],
            timestep: 1.0 / 30.0,
            material: Material::default(),
        };
        let want = tensor_rows(reference.step(&graph, &at_rest).unwrap().positions).unwrap();
        let gap = got
            .iter()
            .zip(&want)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0f32, f32::max);
        out.push(gap);
    }
    assert!(out[1] < 1e-6, "settled: {} from the at-rest step", out[1]);
    assert!(
        out[0] > 1e-5,
        "HOOD's convention is the same step: {}",
        out[0]
    );
}

#[test]
fn presolve_pushes_cloth_to_push_eps_outside_the_nearest_face_plane() {
    use pica::cloth::gnn::presolve::collision_presolve;
    // A tetrahedron body, counter-clockwise faces seen from outside (outward normals).
    let body = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.3, 0.0, 0.0),
        Vec3::new(0.0, 0.3, 0.0),
        Vec3::new(0.0, 0.0, 0.3),
    ];
    let faces: Vec<[u32; 3]> = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
    // Face [0, 1, 3] lies in y = 0 with outward normal −y; its centroid is (0.1, 0, 0.1).
    let centre = Vec3::new(0.1, 0.0, 0.1);
    let eps = 2e-3f32;
    let mut cloth = vec![
        centre + Vec3::new(0.0, 0.01, 0.0), // 1 cm inside, under that face
        centre + Vec3::new(0.0, -0.001, 0.0), // 1 mm outside: within ε, lifted to ε
        centre + Vec3::new(0.0, -0.05, 0.0), // 5 cm outside: untouched
    ];
    let untouched = cloth[2];
    let r = collision_presolve(&mut cloth, &body, &faces, eps).unwrap();
    assert_eq!(r.moved, 2);
    assert!((r.max_shift - 0.012).abs() < 1e-6, "{}", r.max_shift);
    for p in &cloth[..2] {
        assert!((*p - (centre - Vec3::Y * eps)).length() < 1e-6, "{p}");
    }
    assert_eq!(cloth[2], untouched);
    // Off, or without a body, nothing moves.
    let mut again = vec![centre + Vec3::new(0.0, 0.01, 0.0)];
    let before = again.clone();
    collision_presolve(&mut again, &body, &faces, 0.0).unwrap();
    collision_presolve(&mut again, &[], &[], eps).unwrap();
    assert_eq!(again, before);
    // A face naming a missing vertex is an error, not a panic.
    let err = collision_presolve(&mut again, &body[..3], &faces, eps).unwrap_err();
    assert!(err.to_string().contains("face 1 names vertex 3"), "{err}");
}
