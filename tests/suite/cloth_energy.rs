//! Cloth energies: finite-difference gradients (positions and material), rest-state zeros,
//! ballistic inertia, collision shape, and parity with an independent numpy implementation of
//! HOOD's formulas (`scripts/make_hood_energy_fixture.py` → `tests/fixtures/cloth/hood_energy.npz`).

#![allow(deprecated)]

use burn::tensor::{DType, Device, Tensor};
use glam::DVec3;
use ndarray::{ArrayD, IxDyn};
use ndarray_npy::NpzReader;
use pica::cloth::energy::{
    BendingRest, BodyStep, BodySurface, CollisionParams, ContactTensors, Correspondence,
    EnergyValues, MaterialTensors, PotentialParams, bending_energy, closest_point_on_triangle,
    collision_energy, friction_energy, gravity_energy, incremental_potential, inertia_energy,
    positions_tensor, stretching_energy,
};
use pica::cloth::garment::{Garment, GarmentTensors};

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/cloth/hood_energy.npz"
);

fn ad_device() -> Device {
    Device::ndarray().autodiff()
}

fn host_device() -> Device {
    Device::ndarray()
}

fn scalar(t: Tensor<1>) -> f64 {
    t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap()[0]
}

fn values2(t: Tensor<2>) -> Vec<f64> {
    t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap()
}

// ---------------------------------------------------------------- fixture

struct Fixture {
    arrays: std::collections::HashMap<String, ArrayD<f64>>,
    ints: std::collections::HashMap<String, ArrayD<i64>>,
}

impl Fixture {
    fn load() -> Self {
        let mut npz = NpzReader::new(std::fs::File::open(FIXTURE).unwrap()).unwrap();
        let names = npz.names().unwrap();
        let mut arrays = std::collections::HashMap::new();
        let mut ints = std::collections::HashMap::new();
        for n in names {
            let n = n.trim_end_matches(".npy").to_string();
            if let Ok(a) = npz.by_name::<ndarray::OwnedRepr<f64>, IxDyn>(&n) {
                arrays.insert(n, a);
            } else {
                let a = npz.by_name::<ndarray::OwnedRepr<i64>, IxDyn>(&n).unwrap();
                ints.insert(n, a);
            }
        }
        Self { arrays, ints }
    }

    fn f(&self, name: &str) -> Vec<f64> {
        self.arrays[name].iter().copied().collect()
    }

    fn points(&self, name: &str) -> Vec<DVec3> {
        self.f(name)
            .chunks_exact(3)
            .map(|c| DVec3::new(c[0], c[1], c[2]))
            .collect()
    }

    fn tris(&self, name: &str) -> Vec<[u32; 3]> {
        let v: Vec<i64> = self.ints[name].iter().copied().collect();
        v.chunks_exact(3)
            .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
            .collect()
    }

    fn ints(&self, name: &str) -> Vec<i64> {
        self.ints[name].iter().copied().collect()
    }
}

fn assert_close(what: &str, got: f64, want: f64, rel: f64) {
    let err = (got - want).abs();
    assert!(
        err <= rel * want.abs().max(1e-300),
        "{what}: got {got:e}, want {want:e} (rel err {:e})",
        err / want.abs()
    );
}

/// The fixture scene on the host (garment, body frames, state, correspondence from the fixture).
struct Scene {
    garment: Garment,
    body_faces: Vec<[u32; 3]>,
    body_t: Vec<DVec3>,
    body_next: Vec<DVec3>,
    x_t: Vec<DVec3>,
    v_t: Vec<DVec3>,
    x_next: Vec<DVec3>,
    material: [f64; 4],
    corr: Correspondence,
}

fn scene(fx: &Fixture) -> Scene {
    let garment = Garment::from_f64(fx.points("rest"), fx.tris("faces")).unwrap();
    let bary = fx.f("corr_bary");
    let corr = Correspondence::from_parts(
        fx.ints("corr_face").iter().map(|&f| f as u32).collect(),
        bary.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        fx.f("corr_dist"),
    )
    .unwrap();
    let m = fx.f("material");
    Scene {
        garment,
        body_faces: fx.tris("body_faces"),
        body_t: fx.points("body_t"),
        body_next: fx.points("body_next"),
        x_t: fx.points("x_t"),
        v_t: fx.points("v_t"),
        x_next: fx.points("x_next"),
        material: [m[0], m[1], m[2], m[3]],
        corr,
    }
}

struct SceneTensors {
    garment: GarmentTensors,
    material: MaterialTensors,
    contact: ContactTensors,
    x_t: Tensor<2>,
    v_t: Tensor<2>,
    x_next: Tensor<2>,
    y_t: Tensor<2>,
    y_next: Tensor<2>,
}

fn scene_tensors(s: &Scene, device: &Device) -> SceneTensors {
    let dt = DType::F64;
    let params = PotentialParams::default();
    SceneTensors {
        garment: s.garment.tensors(device, dt),
        material: MaterialTensors::from_f64(s.material, device, dt),
        contact: s
            .corr
            .tensors(&s.body_faces, params.friction.radius, device, dt)
            .unwrap(),
        x_t: positions_tensor(&s.x_t, device, dt),
        v_t: positions_tensor(&s.v_t, device, dt),
        x_next: positions_tensor(&s.x_next, device, dt),
        y_t: positions_tensor(&s.body_t, device, dt),
        y_next: positions_tensor(&s.body_next, device, dt),
    }
}

fn potential(t: &SceneTensors, x_next: &Tensor<2>, material: &MaterialTensors) -> EnergyValues {
    let body = BodyStep {
        y_t: t.y_t.clone(),
        y_next: t.y_next.clone(),
        contact: &t.contact,
    };
    incremental_potential(
        &t.garment,
        material,
        x_next,
        &t.x_t,
        &t.v_t,
        Some(&body),
        &PotentialParams::default(),
    )
    .values()
}

// ---------------------------------------------------------------- parity

#[test]
fn rest_data_matches_numpy() {
    let fx = Fixture::load();
    let s = scene(&fx);
    let dm: Vec<f64> = s.garment.dm_inv.iter().flatten().copied().collect();
    for (i, (a, b)) in dm.iter().zip(fx.f("dm_inv")).enumerate() {
        assert!(
            (a - b).abs() < 1e-9 * b.abs().max(1.0),
            "dm_inv[{i}] {a} vs {b}"
        );
    }
    for (a, b) in s.garment.face_area.iter().zip(fx.f("face_area")) {
        assert_close("face area", *a, b, 1e-12);
    }
    for (a, b) in s.garment.vertex_area.iter().zip(fx.f("vertex_area")) {
        assert_close("vertex area", *a, b, 1e-12);
    }
    let he = fx.ints("hinge_edge");
    let hf = fx.ints("hinge_faces");
    let ra = fx.f("rest_angle");
    assert_eq!(s.garment.hinges.len(), ra.len());
    for (i, h) in s.garment.hinges.iter().enumerate() {
        assert_eq!(
            [h.edge[0] as i64, h.edge[1] as i64],
            [he[2 * i], he[2 * i + 1]]
        );
        assert_eq!(
            [h.faces[0] as i64, h.faces[1] as i64],
            [hf[2 * i], hf[2 * i + 1]]
        );
        assert!((h.rest_angle - ra[i]).abs() < 1e-12, "rest angle {i}");
    }
    // The bent grid is curved at rest: some rest angles are far from flat.
    assert!(ra.iter().any(|a| a.abs() > 0.1));
}

#[test]
fn energies_match_numpy_reference() {
    let fx = Fixture::load();
    let s = scene(&fx);
    let device = host_device();
    let t = scene_tensors(&s, &device);
    let got = potential(&t, &t.x_next, &t.material).to_array();
    let want = fx.f("energies");
    let names = pica::cloth::energy::TERM_NAMES;
    for k in 0..6 {
        assert!(want[k] != 0.0, "{} reference is zero", names[k]);
        assert_close(names[k], got[k], want[k], 1e-8);
    }
    let flat = bending_energy(
        &t.garment,
        &t.x_next,
        &t.material.bending,
        BendingRest::Flat,
    );
    assert_close("flat bending", scalar(flat), fx.f("bending_flat")[0], 1e-9);

    // HOOD's own correspondence (nearest face centroid) reproduces HOOD's collision exactly.
    let body = BodySurface::new(&s.body_t, &s.body_faces).unwrap();
    let cen = Correspondence::nearest_centroids(&s.x_t, body);
    let want_face: Vec<u32> = fx.ints("centroid_face").iter().map(|&f| f as u32).collect();
    assert_eq!(cen.face, want_face);
    let contact = cen
        .tensors(&s.body_faces, 3e-3, &device, DType::F64)
        .unwrap();
    let c = collision_energy(&contact, &t.x_next, &t.y_next, CollisionParams::default());
    assert_close(
        "centroid collision",
        scalar(c),
        fx.f("collision_centroid")[0],
        1e-9,
    );
}

#[test]
fn closest_points_match_numpy_reference() {
    let fx = Fixture::load();
    let s = scene(&fx);
    let body = BodySurface::new(&s.body_t, &s.body_faces).unwrap();
    let corr = Correspondence::closest_points(&s.x_t, body);
    // Compare the (unique) closest points and distances, not face ids (ties on shared edges).
    for i in 0..s.x_t.len() {
        let ours = body.point(corr.face[i] as usize, corr.bary[i]);
        let theirs = body.point(s.corr.face[i] as usize, s.corr.bary[i]);
        assert!(
            (ours - theirs).length() < 1e-12,
            "vertex {i}: {ours} vs {theirs}"
        );
        assert!((corr.distance[i] - s.corr.distance[i]).abs() < 1e-12);
        assert!((corr.bary[i].iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
    let body_next = BodySurface::new(&s.body_next, &s.body_faces).unwrap();
    let d = s.corr.signed_distances(&s.x_next, body_next);
    for (a, b) in d.iter().zip(fx.f("signed_distance_next")) {
        assert!((a - b).abs() < 1e-12);
    }
}

#[test]
fn closest_point_on_triangle_regions() {
    let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
    let cases = [
        (DVec3::new(0.2, 0.3, 1.0), [0.5, 0.2, 0.3]), // face interior
        (DVec3::new(-1.0, -1.0, 0.5), [1.0, 0.0, 0.0]), // vertex a
        (DVec3::new(2.0, -0.5, 0.0), [0.0, 1.0, 0.0]), // vertex b
        (DVec3::new(0.5, -2.0, 0.3), [0.5, 0.5, 0.0]), // edge ab
        (DVec3::new(1.0, 1.0, -0.2), [0.0, 0.5, 0.5]), // edge bc
        (DVec3::new(-3.0, 0.25, 0.0), [0.75, 0.0, 0.25]), // edge ca
    ];
    for (p, want) in cases {
        let w = closest_point_on_triangle(p, a, b, c);
        for k in 0..3 {
            assert!((w[k] - want[k]).abs() < 1e-12, "{p}: {w:?} vs {want:?}");
        }
    }
}

#[test]
fn total_gradient_matches_numpy_finite_differences() {
    let fx = Fixture::load();
    let s = scene(&fx);
    let device = ad_device();
    let t = scene_tensors(&s, &device);
    let x = t.x_next.clone().require_grad();
    let body = BodyStep {
        y_t: t.y_t.clone(),
        y_next: t.y_next.clone(),
        contact: &t.contact,
    };
    let total = incremental_potential(
        &t.garment,
        &t.material,
        &x,
        &t.x_t,
        &t.v_t,
        Some(&body),
        &PotentialParams::default(),
    )
    .total();
    let grads = total.backward();
    let g = values2(x.grad(&grads).unwrap());
    let want = fx.f("grad_total");
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (i, (a, b)) in g.iter().zip(&want).enumerate() {
        assert!((a - b).abs() < 1e-5 * scale, "grad[{i}] {a:e} vs {b:e}");
    }
}

// ---------------------------------------------------------------- finite differences

/// Checks autodiff gradients of `energy(x, material)` against central differences, w.r.t. every
/// position coordinate and every material parameter.
fn check_fd(name: &str, energy: &dyn Fn(&SceneTensors, &Tensor<2>, &MaterialTensors) -> Tensor<1>) {
    let fx = Fixture::load();
    let s = scene(&fx);
    let device = ad_device();
    let t = scene_tensors(&s, &device);
    let x = t.x_next.clone().require_grad();
    let mat = t.material.clone().require_grad();
    let e = energy(&t, &x, &mat);
    let e0 = scalar(e.clone());
    assert!(e0.is_finite() && e0 != 0.0, "{name}: energy {e0}");
    let grads = e.backward();
    let gx = values2(x.grad(&grads).unwrap());
    let gm: Vec<f64> = [&mat.density, &mat.lame_mu, &mat.lame_lambda, &mat.bending]
        .iter()
        .map(|p| p.grad(&grads).map_or(0.0, scalar))
        .collect();

    let eval = |xs: &[DVec3], m: [f64; 4]| -> f64 {
        let xt = positions_tensor(xs, &device, DType::F64);
        let mt = MaterialTensors::from_f64(m, &device, DType::F64);
        scalar(energy(&t, &xt, &mt))
    };
    let h = 1e-7;
    let scale = gx.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 0.0, "{name}: zero position gradient");
    for i in 0..s.x_next.len() {
        for c in 0..3 {
            let mut xp = s.x_next.clone();
            let mut xm = s.x_next.clone();
            xp[i][c] += h;
            xm[i][c] -= h;
            let fd = (eval(&xp, s.material) - eval(&xm, s.material)) / (2.0 * h);
            let ad = gx[3 * i + c];
            assert!(
                (fd - ad).abs() < 1e-5 * scale + 1e-12,
                "{name}: ∂E/∂x[{i}][{c}] autodiff {ad:e} vs fd {fd:e}"
            );
        }
    }
    for k in 0..4 {
        let hk = 1e-6 * s.material[k];
        let mut mp = s.material;
        let mut mm = s.material;
        mp[k] += hk;
        mm[k] -= hk;
        let fd = (eval(&s.x_next, mp) - eval(&s.x_next, mm)) / (2.0 * hk);
        let tol = 1e-6 * fd.abs().max(gm[k].abs()) + 1e-15;
        assert!(
            (fd - gm[k]).abs() <= tol,
            "{name}: ∂E/∂material[{k}] autodiff {:e} vs fd {fd:e}",
            gm[k]
        );
    }
}

#[test]
fn stretching_gradient_fd() {
    check_fd("stretching", &|t, x, m| {
        stretching_energy(&t.garment, x, &m.lame_mu, &m.lame_lambda, 4.7e-4)
    });
}

#[test]
fn bending_gradient_fd() {
    check_fd("bending rest-mesh", &|t, x, m| {
        bending_energy(&t.garment, x, &m.bending, BendingRest::RestMesh)
    });
    check_fd("bending flat", &|t, x, m| {
        bending_energy(&t.garment, x, &m.bending, BendingRest::Flat)
    });
}

#[test]
fn inertia_and_gravity_gradient_fd() {
    check_fd("inertia", &|t, x, m| {
        inertia_energy(&t.garment, x, &t.x_t, &t.v_t, &m.density, 1.0 / 30.0)
    });
    check_fd("gravity", &|t, x, m| {
        gravity_energy(&t.garment, x, &m.density, 9.81)
    });
}

#[test]
fn collision_gradient_fd() {
    check_fd("collision", &|t, x, _m| {
        collision_energy(&t.contact, x, &t.y_next, CollisionParams::default())
    });
}

#[test]
fn friction_gradient_fd() {
    check_fd("friction", &|t, x, m| {
        friction_energy(
            &t.garment,
            &t.contact,
            x,
            &t.x_t,
            &t.y_t,
            &t.y_next,
            &m.density,
            9.81,
            Default::default(),
        )
    });
}

// ---------------------------------------------------------------- properties

#[test]
fn stretching_and_bending_vanish_at_curved_rest() {
    let fx = Fixture::load();
    let s = scene(&fx);
    let device = host_device();
    let t = scene_tensors(&s, &device);
    // A rigid motion of the rest shape: rotation about an oblique axis plus a translation.
    let rot = glam::DQuat::from_axis_angle(DVec3::new(1.0, 2.0, -0.5).normalize(), 0.7);
    let moved: Vec<DVec3> = s
        .garment
        .rest
        .iter()
        .map(|p| rot * *p + DVec3::new(0.3, -0.1, 0.2))
        .collect();
    let x = positions_tensor(&moved, &device, DType::F64);
    let st = scalar(stretching_energy(
        &t.garment,
        &x,
        &t.material.lame_mu,
        &t.material.lame_lambda,
        4.7e-4,
    ));
    let be = scalar(bending_energy(
        &t.garment,
        &x,
        &t.material.bending,
        BendingRest::RestMesh,
    ));
    assert!(st.abs() < 1e-20, "stretching at rest {st:e}");
    assert!(be.abs() < 1e-20, "bending at rest {be:e}");
    // HOOD's flat rest penalises the curved rest shape; stretching of a 1 % strain does not vanish.
    let flat = scalar(bending_energy(
        &t.garment,
        &x,
        &t.material.bending,
        BendingRest::Flat,
    ));
    assert!(flat > 1e-7, "flat-rest bending at a curved rest {flat:e}");
    let stretched: Vec<DVec3> = moved.iter().map(|p| *p * 1.01).collect();
    let xs = positions_tensor(&stretched, &device, DType::F64);
    let st1 = scalar(stretching_energy(
        &t.garment,
        &xs,
        &t.material.lame_mu,
        &t.material.lame_lambda,
        4.7e-4,
    ));
    // Uniform scale s: G = ½(s²−1) I, ψ = (μ·2 + ½λ·4) g², E = A h ψ.
    let g = 0.5 * (1.01f64 * 1.01 - 1.0);
    let area: f64 = s.garment.face_area.iter().sum();
    let want = area * 4.7e-4 * (2.0 * s.material[1] + 2.0 * s.material[2]) * g * g;
    assert_close("uniform-scale stretching", st1, want, 1e-9);
}

#[test]
fn inertia_zero_at_ballistic_prediction() {
    let fx = Fixture::load();
    let s = scene(&fx);
    let device = host_device();
    let t = scene_tensors(&s, &device);
    let ballistic = t.x_t.clone() + t.v_t.clone();
    let e = scalar(inertia_energy(
        &t.garment,
        &ballistic,
        &t.x_t,
        &t.v_t,
        &t.material.density,
        1.0 / 30.0,
    ));
    assert!(e.abs() < 1e-25, "inertia at ballistic {e:e}");
    // Moving every vertex by d costs Σm |d|² / (2 dt²).
    let d = DVec3::new(1e-3, -2e-3, 5e-4);
    let shifted = ballistic + positions_tensor(&vec![d; s.x_t.len()], &device, DType::F64);
    let e1 = scalar(inertia_energy(
        &t.garment,
        &shifted,
        &t.x_t,
        &t.v_t,
        &t.material.density,
        1.0 / 30.0,
    ));
    let mass: f64 = s.garment.vertex_masses(s.material[0]).iter().sum();
    assert_close(
        "shifted inertia",
        e1,
        mass * d.length_squared() * 900.0 / 2.0,
        1e-9,
    );
}

#[test]
fn collision_zero_outside_margin_and_cubic_inside() {
    // One cloth vertex above a single upward-facing body triangle.
    let device = host_device();
    let body = vec![
        DVec3::new(-1.0, 0.0, -1.0),
        DVec3::new(-1.0, 0.0, 2.0),
        DVec3::new(2.0, 0.0, -1.0),
    ];
    let faces = vec![[0u32, 1, 2]];
    let surface = BodySurface::new(&body, &faces).unwrap();
    assert!(surface.normal(0).y > 0.99);
    let params = CollisionParams::default();
    let energy_at = |height: f64| {
        let p = vec![DVec3::new(0.1, height, 0.2)];
        let corr = Correspondence::closest_points(&p, surface);
        let contact = corr.tensors(&faces, 3e-3, &device, DType::F64).unwrap();
        let x = positions_tensor(&p, &device, DType::F64);
        let y = positions_tensor(&body, &device, DType::F64);
        scalar(collision_energy(&contact, &x, &y, params))
    };
    for h in [params.eps, params.eps * 1.5, 0.01, 0.5] {
        assert_eq!(energy_at(h), 0.0, "outside ε at height {h}");
    }
    let mut last = 0.0;
    for depth in [1e-4, 5e-4, 1e-3, 2e-3, 4e-3] {
        let e = energy_at(params.eps - depth);
        assert!(e > last, "collision grows with depth");
        assert_close("cubic penalty", e, params.weight * depth.powi(3), 1e-9);
        last = e;
    }
    // Below the surface (negative distance) it keeps growing cubically in ε − d.
    assert_close(
        "penetrating",
        energy_at(-3e-3),
        params.weight * (5e-3f64).powi(3),
        1e-9,
    );
}

#[test]
fn friction_zero_without_slip_and_mask() {
    let fx = Fixture::load();
    let s = scene(&fx);
    let device = host_device();
    let t = scene_tensors(&s, &device);
    // Cloth moving exactly with the paired body points: no slip, friction (almost) zero.
    let body_t = BodySurface::new(&s.body_t, &s.body_faces).unwrap();
    let body_n = BodySurface::new(&s.body_next, &s.body_faces).unwrap();
    let follow: Vec<DVec3> = (0..s.x_t.len())
        .map(|i| {
            let f = s.corr.face[i] as usize;
            s.x_t[i] + body_n.point(f, s.corr.bary[i]) - body_t.point(f, s.corr.bary[i])
        })
        .collect();
    let x = positions_tensor(&follow, &device, DType::F64);
    let fr = |x: &Tensor<2>| {
        scalar(friction_energy(
            &t.garment,
            &t.contact,
            x,
            &t.x_t,
            &t.y_t,
            &t.y_next,
            &t.material.density,
            9.81,
            Default::default(),
        ))
    };
    assert!(fr(&x) < 1e-15, "friction without slip {:e}", fr(&x));
    // A tangential slip of 1 mm of the masked vertices costs μ m g · 1 mm each.
    let slip = DVec3::new(1e-3, 0.0, 0.0); // along x: tangential to the (nearly horizontal) body
    let moved: Vec<DVec3> = follow.iter().map(|p| *p + slip).collect();
    let e = fr(&positions_tensor(&moved, &device, DType::F64));
    let mass = s.garment.vertex_masses(s.material[0]);
    let masked: f64 = (0..mass.len())
        .filter(|&i| s.corr.distance[i] < 3e-3)
        .map(|i| mass[i])
        .sum();
    assert!(masked > 0.0);
    // The body faces are not exactly horizontal (bump), so allow the tangential projection to differ.
    assert_close(
        "friction of a 1 mm slip",
        e,
        0.5 * 9.81 * masked * 1e-3,
        2e-2,
    );
}

#[test]
fn garment_rejects_degenerate_faces() {
    let rest = vec![DVec3::ZERO, DVec3::X, DVec3::X * 2.0];
    let err = Garment::from_f64(rest, vec![[0, 1, 2]])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("face 0") && err.contains("degenerate"),
        "{err}"
    );
    let err = Garment::from_f64(vec![DVec3::ZERO; 3], vec![[0, 1, 5]])
        .unwrap_err()
        .to_string();
    assert!(err.contains("indexes past"), "{err}");
}

#[test]
fn lumped_masses_sum_to_density_times_area() {
    let fx = Fixture::load();
    let s = scene(&fx);
    let total: f64 = s.garment.vertex_masses(0.2).iter().sum();
    let area: f64 = s.garment.face_area.iter().sum();
    assert_close("total mass", total, 0.2 * area, 1e-12);
}

// ---------------------------------------------------------------- evaluation (HOOD §8.2)

use pica::cloth::eval::{BodySequence, EvalConfig, EvalSequence, evaluate, penetration_fraction};

fn flat_grid(n: usize, size: f64, height: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let u = i as f64 / (n - 1) as f64 * size - size / 2.0;
            let w = j as f64 / (n - 1) as f64 * size - size / 2.0;
            p.push(DVec3::new(u, height, w));
        }
    }
    let mut f = Vec::new();
    for i in 0..n - 1 {
        for j in 0..n - 1 {
            let (a, b, c, d) = (
                i * n + j,
                (i + 1) * n + j,
                i * n + j + 1,
                (i + 1) * n + j + 1,
            );
            // Counter-clockwise seen from +y: normals point up.
            f.push([a as u32, c as u32, d as u32]);
            f.push([a as u32, d as u32, b as u32]);
        }
    }
    (p, f)
}

fn write_sequence(path: &std::path::Path, seq: &EvalSequence) {
    let frames = |fs: &[Vec<DVec3>]| {
        let (t, v) = (fs.len(), fs[0].len());
        let data: Vec<f32> = fs
            .iter()
            .flatten()
            .flat_map(|p| p.to_array())
            .map(|x| x as f32)
            .collect();
        ndarray::Array3::from_shape_vec((t, v, 3), data).unwrap()
    };
    let faces = |fs: &[[u32; 3]]| {
        let data: Vec<i64> = fs.iter().flatten().map(|&v| v as i64).collect();
        ndarray::Array2::from_shape_vec((fs.len(), 3), data).unwrap()
    };
    let mut out = pica::io::npz::NpzOut::create(path).unwrap();
    out.add("cloth_positions", &frames(&seq.cloth)).unwrap();
    out.add("cloth_faces", &faces(&seq.cloth_faces)).unwrap();
    if let Some(body) = &seq.body {
        out.add("body_positions", &frames(&body.frames)).unwrap();
        out.add("body_faces", &faces(&body.faces)).unwrap();
    }
    out.finish().unwrap();
}

#[test]
fn eval_of_a_resting_cloth_is_gravity_only() {
    // Three identical frames at the rest shape, no body: only gravity, and its gradient
    // m_i g ŷ gives grad_norm = g ρ mean_i(A_i).
    let (rest, faces) = flat_grid(5, 0.2, 0.7);
    let seq = EvalSequence {
        rest: rest.clone(),
        cloth_faces: faces.clone(),
        cloth: vec![rest.clone(); 4],
        body: None,
        material: None,
        pinned: vec![],
    };
    let dir = std::env::temp_dir().join(format!("pica-cloth-eval-{}", std::process::id()));
    let path = dir.join("rest.npz");
    write_sequence(&path, &seq);
    let loaded = EvalSequence::load_npz(&path).unwrap();
    assert_eq!(loaded.frame_count(), 4);
    assert_eq!(loaded.cloth_faces, faces);
    let config = EvalConfig::default();
    let mut seen = Vec::new();
    let report = evaluate(&loaded, &config, |t| seen.push(t)).unwrap();
    assert_eq!(seen, vec![2, 3]);
    assert_eq!(report.frames.len(), 2);
    let garment = Garment::from_f64(rest.clone(), faces).unwrap();
    let rho = f64::from(config.material.density);
    let masses = garment.vertex_masses(rho);
    let gravity: f64 = masses.iter().zip(&rest).map(|(m, p)| m * 9.81 * p.y).sum();
    let grad_norm = 9.81 * masses.iter().sum::<f64>() / masses.len() as f64;
    for f in &report.frames {
        assert!(f.terms.stretching.abs() < 1e-12 && f.terms.bending.abs() < 1e-12);
        assert!(f.terms.inertia.abs() < 1e-18);
        assert_eq!(f.terms.collision, 0.0);
        assert_eq!(f.terms.friction, 0.0);
        assert_close("gravity", f.terms.gravity, gravity, 1e-6);
        assert_close("grad norm", f.grad_norm, grad_norm, 1e-5);
        assert_eq!(f.penetration_fraction, 0.0);
        assert!(f.max_edge_strain < 1e-9, "a resting garment has no strain");
    }
    assert_eq!(report.mean.n_steps, 2);
    assert_close("mean total", report.mean.total, gravity, 1e-6);
    let json_path = dir.join("rest.eval.json");
    report.write_json(&json_path).unwrap();
    let back: pica::cloth::eval::EvalReport =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    assert_eq!(back.frames.len(), 2);
    assert_close("json total", back.mean.total, report.mean.total, 1e-12);
    let table = report.table();
    assert!(
        table.contains("grad_norm") && table.lines().count() == 4,
        "{table}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn eval_frame_equals_incremental_potential() {
    // The fixture scene as a 3-frame sequence: eval's frame 2 is exactly the potential's terms.
    let fx = Fixture::load();
    let s = scene(&fx);
    let x_prev: Vec<DVec3> = s.x_t.iter().zip(&s.v_t).map(|(x, v)| *x - *v).collect();
    let seq = EvalSequence {
        rest: s.garment.rest.clone(),
        cloth_faces: s.garment.faces.clone(),
        cloth: vec![x_prev, s.x_t.clone(), s.x_next.clone()],
        body: Some(BodySequence {
            frames: vec![s.body_t.clone(), s.body_t.clone(), s.body_next.clone()],
            faces: s.body_faces.clone(),
        }),
        material: None,
        pinned: vec![],
    };
    let config = EvalConfig {
        params: PotentialParams::default(),
        ..EvalConfig::default()
    };
    let config = EvalConfig {
        material: pica::cloth::Material::from_array(s.material.map(|v| v as f32)).unwrap(),
        ..config
    };
    let report = evaluate(&seq, &config, |_| {}).unwrap();
    let f = report.frames[0];
    let want = fx.f("energies");
    // Material goes through f32 here (Material stores f32), so compare at f32 precision.
    for (k, name) in pica::cloth::energy::TERM_NAMES.iter().enumerate() {
        assert_close(name, f.terms.to_array()[k], want[k], 1e-6);
    }
    let g = fx.f("grad_total");
    let mean_norm = g
        .chunks_exact(3)
        .map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt())
        .sum::<f64>()
        / 16.0;
    assert_close("grad norm", f.grad_norm, mean_norm, 1e-5);
    let pen = fx
        .f("signed_distance_next")
        .iter()
        .filter(|&&d| d < 1e-3)
        .count() as f64
        / 16.0;
    assert!(pen > 0.0);
    assert_close("penetration fraction", f.penetration_fraction, pen, 1e-12);
}

#[test]
fn penetration_fraction_counts_vertices_within_margin() {
    let (body, bf) = flat_grid(3, 2.0, 0.0);
    let surface = BodySurface::new(&body, &bf).unwrap();
    // Heights: two below the surface, one inside the 1 mm margin, three clear of it.
    let heights = [-0.01, -1e-4, 5e-4, 1.5e-3, 0.01, 0.3];
    let pts: Vec<DVec3> = heights
        .iter()
        .enumerate()
        .map(|(i, &h)| DVec3::new(0.1 * i as f64 - 0.3, h, 0.05 * i as f64 - 0.1))
        .collect();
    assert_close(
        "fraction",
        penetration_fraction(&pts, surface, 1e-3),
        0.5,
        1e-12,
    );
    assert_eq!(penetration_fraction(&pts, surface, -0.02), 0.0);
}

#[test]
fn sequence_errors_name_file_and_field() {
    let dir = std::env::temp_dir().join(format!("pica-cloth-bad-{}", std::process::id()));
    let (rest, faces) = flat_grid(3, 0.1, 0.0);
    let mut seq = EvalSequence {
        rest: rest.clone(),
        cloth_faces: faces.clone(),
        cloth: vec![rest.clone(); 2],
        body: None,
        material: None,
        pinned: vec![],
    };
    let path = dir.join("short.npz");
    write_sequence(&path, &seq);
    let err = EvalSequence::load_npz(&path).unwrap_err().to_string();
    assert!(
        err.contains("short.npz") && err.contains("cloth_positions") && err.contains("3 frames"),
        "{err}"
    );

    seq.cloth = vec![rest.clone(); 3];
    seq.cloth_faces[1] = [0, 1, 99];
    let path = dir.join("badface.npz");
    write_sequence(&path, &seq);
    let err = EvalSequence::load_npz(&path).unwrap_err().to_string();
    assert!(
        err.contains("badface.npz") && err.contains("cloth_faces") && err.contains("99"),
        "{err}"
    );

    seq.cloth_faces = faces;
    seq.body = Some(BodySequence {
        frames: vec![rest.clone(); 2],
        faces: vec![[0, 1, 2]],
    });
    let path = dir.join("badbody.npz");
    write_sequence(&path, &seq);
    let err = EvalSequence::load_npz(&path).unwrap_err().to_string();
    assert!(
        err.contains("body_positions") && err.contains("3 frames"),
        "{err}"
    );

    let err = EvalSequence::load_npz(dir.join("missing.npz"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("missing.npz"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn cli_cloth_eval_prints_table_and_writes_json() {
    let dir = std::env::temp_dir().join(format!("pica-cloth-cli-{}", std::process::id()));
    let (rest, faces) = flat_grid(4, 0.2, 0.01);
    let (body, bf) = flat_grid(3, 1.0, 0.0);
    let frames: Vec<Vec<DVec3>> = (0..4)
        .map(|t| {
            rest.iter()
                .map(|p| *p - DVec3::Y * (2e-3 * t as f64))
                .collect()
        })
        .collect();
    let seq = EvalSequence {
        rest: rest.clone(),
        cloth_faces: faces,
        cloth: frames,
        body: Some(BodySequence {
            frames: vec![body; 4],
            faces: bf,
        }),
        material: None,
        pinned: vec![],
    };
    let path = dir.join("fall.npz");
    write_sequence(&path, &seq);
    let json = dir.join("out.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(["cloth", "eval"])
        .arg(&path)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("penetration") && stdout.contains("mean"),
        "{stdout}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["mean"]["n_steps"], 2);
    // Frame 3 sits at 4 mm: clear of the 1 mm margin; inertia is zero (constant velocity).
    let f3 = &report["frames"][1];
    assert_eq!(f3["penetration_fraction"], 0.0);
    assert!(f3["terms"]["inertia"].as_f64().unwrap() < 1e-12);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn host_entry_point_matches_numpy_gradient() {
    use pica::cloth::energy::{HostBodyStep, potential_and_gradient};
    let fx = Fixture::load();
    let s = scene(&fx);
    // Material rounded to f32 (pica::cloth::Material) changes the energies by ~1e-7 relative.
    let material = pica::cloth::Material::from_array(s.material.map(|v| v as f32)).unwrap();
    let step = HostBodyStep {
        y_t: &s.body_t,
        y_next: &s.body_next,
        faces: &s.body_faces,
        correspondence: &s.corr,
    };
    let (values, grad) = potential_and_gradient(
        &s.garment,
        &material,
        &s.x_next,
        &s.x_t,
        &s.v_t,
        Some(step),
        &PotentialParams::default(),
    )
    .unwrap();
    let want = fx.f("energies");
    for (got, want) in values.to_array().iter().zip(&want) {
        assert_close("host term", *got, *want, 1e-6);
    }
    let g = fx.f("grad_total");
    let scale = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (i, p) in grad.iter().enumerate() {
        for c in 0..3 {
            assert!((p[c] - g[3 * i + c]).abs() < 1e-5 * scale, "grad[{i}][{c}]");
        }
    }
    // Wrong-sized state is an error, not a panic.
    let err = potential_and_gradient(
        &s.garment,
        &material,
        &s.x_next[..3],
        &s.x_t,
        &s.v_t,
        None,
        &PotentialParams::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("x_next"), "{err}");
}

#[test]
fn float32_tensors_agree_with_float64() {
    let fx = Fixture::load();
    let s = scene(&fx);
    let device = ad_device();
    let params = PotentialParams::default();
    let run = |dtype: DType| {
        let g = s.garment.tensors(&device, dtype);
        let m = MaterialTensors::from_f64(s.material, &device, dtype);
        let contact = s.corr.tensors(&s.body_faces, 3e-3, &device, dtype).unwrap();
        let x = positions_tensor(&s.x_next, &device, dtype).require_grad();
        let body = BodyStep {
            y_t: positions_tensor(&s.body_t, &device, dtype),
            y_next: positions_tensor(&s.body_next, &device, dtype),
            contact: &contact,
        };
        let xt = positions_tensor(&s.x_t, &device, dtype);
        let vt = positions_tensor(&s.v_t, &device, dtype);
        let terms = incremental_potential(&g, &m, &x, &xt, &vt, Some(&body), &params);
        let values = terms.values();
        let grads = terms.total().backward();
        (values, values2(x.grad(&grads).unwrap()))
    };
    let (v64, g64) = run(DType::F64);
    let (v32, g32) = run(DType::F32);
    // Stretching and bending are differences of nearly equal f32 numbers: a few 1e-3 relative.
    let tol = [5e-3, 5e-2, 1e-2, 1e-6, 1e-4, 1e-3];
    for ((a, b), tol) in v32.to_array().iter().zip(v64.to_array()).zip(tol) {
        assert_close("f32 term", *a, b, tol);
    }
    let scale = g64.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (a, b) in g32.iter().zip(&g64) {
        assert!((a - b).abs() < 1e-3 * scale, "f32 grad {a} vs {b}");
    }
}

#[test]
fn bvh_correspondence_matches_brute_force() {
    let fx = Fixture::load();
    let s = scene(&fx);
    let surface = BodySurface::new(&s.body_t, &s.body_faces).unwrap();
    let mesh = pica::geometry::Mesh::new(
        s.body_t.iter().map(|p| p.as_vec3()).collect(),
        s.body_faces.clone(),
    )
    .unwrap();
    let bvh = pica::geometry::TriangleBvh::new(&mesh).unwrap();
    // Queries spread over and around the patch, plus the cloth vertices.
    let mut pts = s.x_t.clone();
    for i in 0..50 {
        let a = i as f64 * 0.37;
        pts.push(DVec3::new(
            0.12 * a.sin(),
            0.05 * (1.3 * a).cos(),
            0.12 * (0.7 * a).cos(),
        ));
    }
    let fast = Correspondence::from_bvh(&pts, &bvh, surface).unwrap();
    let exact = Correspondence::closest_points(&pts, surface);
    for i in 0..pts.len() {
        let a = surface.point(fast.face[i] as usize, fast.bary[i]);
        let b = surface.point(exact.face[i] as usize, exact.bary[i]);
        assert!((a - b).length() < 1e-6, "query {i}: {a} vs {b}");
        assert!((fast.distance[i] - exact.distance[i]).abs() < 1e-6);
    }
}

#[test]
fn garment_hinges_match_geometry_hinges() {
    let fx = Fixture::load();
    let s = scene(&fx);
    let mesh = pica::geometry::Mesh::new(
        s.garment.rest.iter().map(|p| p.as_vec3()).collect(),
        s.garment.faces.clone(),
    )
    .unwrap();
    let theirs = pica::geometry::hinges(&mesh);
    assert_eq!(theirs.len(), s.garment.hinges.len());
    for (a, b) in s.garment.hinges.iter().zip(&theirs) {
        assert_eq!(a.edge, b.edge);
        assert_eq!(a.faces, b.faces);
    }
}

#[test]
fn single_triangle_without_hinges() {
    use pica::cloth::energy::potential_and_gradient;
    let rest = vec![DVec3::ZERO, DVec3::X * 0.1, DVec3::Z * 0.1];
    let garment = Garment::from_f64(rest.clone(), vec![[0, 1, 2]]).unwrap();
    assert!(garment.hinges.is_empty());
    let x_next: Vec<DVec3> = rest.iter().map(|p| *p * 1.02).collect();
    let zero = vec![DVec3::ZERO; 3];
    let material = pica::cloth::Material::default();
    let (values, grad) = potential_and_gradient(
        &garment,
        &material,
        &x_next,
        &rest,
        &zero,
        None,
        &PotentialParams::default(),
    )
    .unwrap();
    assert_eq!(values.bending, 0.0);
    assert!(values.stretching > 0.0 && values.inertia > 0.0);
    // Stretching pulls the corners back towards the rest shape; momentum ones too.
    let centroid = x_next.iter().sum::<DVec3>() / 3.0;
    for (p, g) in x_next.iter().zip(&grad) {
        let outward = (*p - centroid).normalize();
        assert!(
            g.dot(outward) > 0.0,
            "gradient points outward (energy grows outward)"
        );
    }
}

#[test]
fn eval_reads_the_simulator_layout_and_its_material() {
    // `pica cloth simulate` writes positions/faces/material/fps (+ body_positions/body_faces).
    let dir = std::env::temp_dir().join(format!("pica-cloth-simlayout-{}", std::process::id()));
    let (rest, faces) = flat_grid(3, 0.1, 0.5);
    let frames = ndarray::Array3::from_shape_fn((3, rest.len(), 3), |(_, v, k)| rest[v][k] as f32);
    let f = ndarray::Array2::from_shape_fn((faces.len(), 3), |(i, k)| faces[i][k] as i64);
    let path = dir.join("sim.npz");
    let mut out = pica::io::npz::NpzOut::create(&path).unwrap();
    out.add("positions", &frames).unwrap();
    out.add("faces", &f).unwrap();
    out.add(
        "material",
        &ndarray::arr1(&[0.3f32, 20000.0, 30000.0, 1e-5]),
    )
    .unwrap();
    out.add("fps", &ndarray::arr0(30.0f64)).unwrap();
    out.finish().unwrap();
    let seq = EvalSequence::load_npz(&path).unwrap();
    assert_eq!(seq.frame_count(), 3);
    assert_eq!(seq.cloth_faces, faces);
    assert_eq!(seq.material.unwrap().density, 0.3);
    let json = dir.join("sim.json");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(["cloth", "eval"])
        .arg(&path)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!((report["material"]["density"].as_f64().unwrap() - 0.3).abs() < 1e-6);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bending_wraps_through_a_full_fold() {
    // Two triangles on the edge (0,0,0)–(1,0,0); the second wing rotated by φ about the edge.
    let wing = |phi: f64| DVec3::new(0.5, -phi.cos(), -phi.sin());
    let rest_phi = std::f64::consts::PI - 0.1;
    let rest = vec![
        DVec3::ZERO,
        DVec3::X,
        DVec3::new(0.5, 1.0, 0.0),
        wing(rest_phi),
    ];
    let faces = vec![[0, 1, 2], [1, 0, 3]];
    let garment = Garment::from_f64(rest.clone(), faces).unwrap();
    assert_eq!(garment.hinges.len(), 1);
    assert!((garment.hinges[0].rest_angle.abs() - rest_phi).abs() < 1e-12);
    let device = host_device();
    let g = garment.tensors(&device, DType::F64);
    let k = MaterialTensors::from_f64([0.2, 1e4, 1e4, 2.0], &device, DType::F64).bending;
    let energy = |phi: f64| {
        let mut x = rest.clone();
        x[3] = wing(phi);
        scalar(bending_energy(
            &g,
            &positions_tensor(&x, &device, DType::F64),
            &k,
            BendingRest::RestMesh,
        ))
    };
    // Edge length 1, rest areas 0.5 + 0.5: E = k · 1/4 · Δθ² / 2.
    for dphi in [0.05, 0.2, -0.15] {
        let want = 2.0 * 0.25 * dphi * dphi / 2.0;
        assert_close("wrapped bending", energy(rest_phi + dphi), want, 1e-9);
    }
}

#[test]
fn sequence_distance_measures_a_known_offset() {
    // A 3-vertex garment over 4 frames; the other sequence is it shifted by 2 mm (frames 0–1)
    // and 6 mm (frames 2–3), vertex 0 pinned (left out).
    let rest = vec![
        DVec3::ZERO,
        DVec3::new(0.1, 0.0, 0.0),
        DVec3::new(0.0, 0.0, 0.1),
    ];
    let seq = |shift: &dyn Fn(usize) -> f64| EvalSequence {
        rest: rest.clone(),
        cloth_faces: vec![[0, 1, 2]],
        cloth: (0..4)
            .map(|t| rest.iter().map(|p| *p + DVec3::Y * shift(t)).collect())
            .collect(),
        body: None,
        material: None,
        pinned: vec![0],
    };
    let a = seq(&|_| 0.0);
    let b = seq(&|t| if t < 2 { 2e-3 } else { 6e-3 });
    let d = pica::cloth::eval::sequence_distance(&a, &b).unwrap();
    assert_eq!(d.frames, 4);
    assert!((d.mean - 4e-3).abs() < 1e-12, "{}", d.mean);
    assert!((d.p95 - 6e-3).abs() < 1e-12 && (d.max - 6e-3).abs() < 1e-12);
    assert!((d.per_frame[0] - 2e-3).abs() < 1e-12 && (d.per_frame[3] - 6e-3).abs() < 1e-12);
    let mut c = seq(&|_| 0.0);
    c.rest.pop();
    let e = pica::cloth::eval::sequence_distance(&a, &c)
        .unwrap_err()
        .to_string();
    assert!(e.contains("same garment"), "{e}");
}
