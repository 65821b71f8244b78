//! Parity with HOOD's own code: `tests/fixtures/cloth/hood_gnn/` (made by
//! `scripts/make_hood_gnn_fixture.py` from HOOD at 9bc1076) holds a latent-16 postcvpr
//! checkpoint and one step's inputs, intermediates and outputs. pica loads the `.pth`, builds the
//! same graph features and reproduces HOOD's accelerations and positions.

#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use glam::{DVec3, Vec3};
use pica::cloth::Material;
use pica::cloth::garment::Garment;
use pica::cloth::gnn::hood::{from_hood_state_dict, infer_hood_config};
use pica::cloth::gnn::{
    ClothGraph, EdgeSet, MaterialInputs, NodeType, StepState, build_features, tensor_rows,
    triangles_to_edges,
};
use pica::io::npz::NpzArchive;
use std::path::{Path, PathBuf};

/// The fixture folder: the committed latent-16 one, or `PICA_HOOD_FIXTURE` (another output of
/// the script, e.g. `--latent 128`, with `PICA_HOOD_FIXTURE_LATENT` its width).
fn dir() -> PathBuf {
    match std::env::var_os("PICA_HOOD_FIXTURE") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cloth/hood_gnn"),
    }
}

fn latent() -> usize {
    std::env::var("PICA_HOOD_FIXTURE_LATENT").map_or(16, |v| {
        v.parse()
            .expect("PICA_HOOD_FIXTURE_LATENT is the fixture's latent width")
    })
}

struct Fixture(NpzArchive);

impl Fixture {
    fn floats(&mut self, k: &str) -> Vec<f32> {
        self.0.f32(k).unwrap().iter().copied().collect()
    }
    fn points(&mut self, k: &str) -> Vec<Vec3> {
        self.floats(k)
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect()
    }
    fn ints(&mut self, k: &str) -> Vec<i64> {
        self.0.i64(k).unwrap().iter().copied().collect()
    }
    fn edges(&mut self, k: &str) -> EdgeSet {
        let e = self.0.i64(k).unwrap();
        let n = e.shape()[1];
        EdgeSet {
            senders: (0..n).map(|i| e[[0, i]] as u32).collect(),
            receivers: (0..n).map(|i| e[[1, i]] as u32).collect(),
        }
    }
}

/// `max |a − b| / max |b|`.
fn rel(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().map(|v| v.abs()).fold(0.0f32, f32::max) as f64;
    let err = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max) as f64;
    err / scale.max(1e-30)
}

fn flat(p: &[Vec3]) -> Vec<f32> {
    p.iter().flat_map(|q| q.to_array()).collect()
}

#[test]
fn one_step_reproduces_hood() {
    let device = burn::tensor::Device::ndarray();
    let pth = dir().join("weights.pth");
    let sd = pica::io::pth::read_state_dict(&pth, Some("training_module")).unwrap();
    let config = infer_hood_config(&sd, &pth).unwrap();
    assert_eq!(
        (
            config.latent_size,
            config.mlp_hidden_layers,
            config.coarse_levels
        ),
        (latent(), 2, 3)
    );
    let gnn = from_hood_state_dict(&sd, config, &pth, &device).unwrap();

    let mut fx = Fixture(NpzArchive::open(dir().join("step.npz")).unwrap());
    let rest: Vec<DVec3> = fx
        .points("cloth_rest")
        .iter()
        .map(|p| p.as_dvec3())
        .collect();
    let faces: Vec<[u32; 3]> = fx
        .ints("cloth_faces")
        .chunks_exact(3)
        .map(|f| [f[0] as u32, f[1] as u32, f[2] as u32])
        .collect();
    let garment = Garment::from_f64(rest, faces.clone()).unwrap();
    let pinned: Vec<usize> = fx
        .ints("node_type")
        .iter()
        .enumerate()
        .filter(|(_, t)| **t == 3)
        .map(|(i, _)| i)
        .collect();
    assert_eq!(pinned.len(), 24);
    // Our mesh edges are HOOD's, in HOOD's order.
    let mesh = fx.edges("mesh_edges");
    assert_eq!(triangles_to_edges(&faces), mesh);
    let coarse: Vec<EdgeSet> = (0..3)
        .map(|i| fx.edges(&format!("coarse_edges_{i}")))
        .collect();
    let level: Vec<u8> = fx.ints("vertex_level").iter().map(|&l| l as u8).collect();
    let graph = ClothGraph::from_parts(&garment, &pinned, mesh, coarse, level).unwrap();
    // Masses: HOOD's v_mass.
    let v_mass = fx.floats("v_mass");
    let m = fx.floats("material");
    let material = Material::from_array([m[0], m[1], m[2], m[3]]).unwrap();
    for (v, hm) in v_mass.iter().enumerate() {
        let ours = material.density as f64 * graph.vertex_area[v];
        assert!(
            (ours - *hm as f64).abs() <= 1e-6 * *hm as f64,
            "vertex {v} mass"
        );
    }
    let mi = MaterialInputs::new(&material).columns();
    let hi = fx.floats("material_input");
    for k in 0..3 {
        assert!(
            (mi[k] - hi[k]).abs() < 1e-6,
            "material input {k}: {} vs {}",
            mi[k],
            hi[k]
        );
    }

    let (prev, pos, target, vel) = (
        fx.points("cloth_prev"),
        fx.points("cloth_pos"),
        fx.points("cloth_target"),
        fx.points("cloth_velocity"),
    );
    let (bprev, bpos, bnext) = (
        fx.points("body_prev"),
        fx.points("body_pos"),
        fx.points("body_next"),
    );
    let body_faces: Vec<[u32; 3]> = fx
        .ints("body_faces")
        .chunks_exact(3)
        .map(|f| [f[0] as u32, f[1] as u32, f[2] as u32])
        .collect();
    let body_type: Vec<NodeType> = fx
        .ints("body_vertex_type")
        .iter()
        .map(|&t| {
            if t == 2 {
                NodeType::ObstacleOmit
            } else {
                NodeType::Obstacle
            }
        })
        .collect();
    let timestep = fx.floats("timestep")[0];
    let state = StepState {
        cloth_prev: &prev,
        cloth_pos: &pos,
        cloth_target: &target,
        cloth_velocity: &vel,
        body_prev: &bprev,
        body_pos: &bpos,
        body_next: &bnext,
        body_faces: &body_faces,
        body_type: &body_type,
        timestep,
        material,
    };

    // Features, against HOOD's intermediates.
    let mut norms = gnn.normalizers.clone();
    let f = build_features(&graph, &state, 0.03, &mut norms, false).unwrap();
    let world = fx.edges("world_edges");
    assert_eq!(f.body_edges.cloth, world.senders);
    assert_eq!(f.body_edges.body, world.receivers);
    let active: Vec<u32> = fx.ints("active_body").iter().map(|&v| v as u32).collect();
    assert_eq!(f.active_body, active);
    let r = rel(&f.mesh.features, &fx.floats("mesh_edge_features"));
    assert!(r < 1e-4, "mesh edge features: rel {r:e}");
    for i in 0..3 {
        let r = rel(
            &f.coarse[i].features,
            &fx.floats(&format!("coarse_edge_features_{i}")),
        );
        assert!(r < 1e-4, "coarse {i} edge features: rel {r:e}");
    }
    let r = rel(&f.world.features, &fx.floats("world_edge_features"));
    assert!(r < 1e-4, "body edge features: rel {r:e}");
    let nodes = gnn.network.node_features(
        &f,
        &gnn.normalizers.node.mean(),
        &gnn.normalizers.node.std(),
        &device,
    );
    let ours: Vec<f32> = nodes.into_data().to_vec().unwrap();
    let r = rel(&ours, &fx.floats("node_features"));
    assert!(r < 1e-4, "node features: rel {r:e}");

    // The step.
    let out = gnn.step(&graph, &state).unwrap();
    let acc = flat(&tensor_rows(out.acceleration).unwrap());
    let r_acc = rel(&acc, &fx.floats("acceleration"));
    let x = tensor_rows(out.positions).unwrap();
    let hx = fx.points("pred_pos");
    // Positions: the predicted displacement x' − x relative to HOOD's.
    let d_ours: Vec<f32> = x
        .iter()
        .zip(&pos)
        .flat_map(|(a, b)| (*a - *b).to_array())
        .collect();
    let d_hood: Vec<f32> = hx
        .iter()
        .zip(&pos)
        .flat_map(|(a, b)| (*a - *b).to_array())
        .collect();
    let r_pos = rel(&d_ours, &d_hood);
    let v = flat(&tensor_rows(out.velocity).unwrap());
    let r_vel = rel(&v, &fx.floats("pred_velocity"));
    println!(
        "HOOD parity: acceleration rel {r_acc:.2e}, displacement rel {r_pos:.2e}, velocity rel {r_vel:.2e}"
    );
    assert!(r_acc < 1e-4, "acceleration: rel {r_acc:e}");
    assert!(r_pos < 1e-4, "positions: rel {r_pos:e}");
    assert!(r_vel < 1e-4, "velocity: rel {r_vel:e}");
}
