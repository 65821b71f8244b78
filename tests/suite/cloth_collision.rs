//! Body-vertex → cloth-face collision in the implicit solver: the penalty's gradient and Hessian
//! against finite differences (per element and assembled into the step's system), a sharp body
//! spike pushed into a sheet (held below it with the term, through it without: negative
//! control), the config switch, and the face-based penetration metric of `pica cloth eval`.

// Index loops mirror the matrix equations being checked.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;
use pica::cloth::Material;
use pica::cloth::solver::contact::{FaceContact, Penalty};
use pica::cloth::solver::stvk::Projection;
use pica::cloth::solver::{
    BodyStep, ClothModel, ClothSimConfig, ClothSimulator, SolverConfig, StepProblem,
};

const PENALTY: Penalty = Penalty {
    weight: 5e5,
    margin: 2e-3,
};

/// A flat `(n+1)²`-vertex sheet of side `size` in the plane y = 0, faces wound so that their
/// normal is +y; each quad `(i, j)` is split along its `(i, j)–(i+1, j+1)` diagonal.
fn sheet(n: usize, size: f64) -> (Vec<DVec3>, Vec<[usize; 3]>) {
    let h = size / n as f64;
    let id = |i: usize, j: usize| j * (n + 1) + i;
    let rest = (0..=n)
        .flat_map(|j| (0..=n).map(move |i| DVec3::new(i as f64 * h, 0.0, j as f64 * h)))
        .collect();
    let mut faces = Vec::new();
    for j in 0..n {
        for i in 0..n {
            // (x, z) plane: a→b along +x, a→d along +z; (b−a)×(d−a) = x×z = −y, so wind a, d, b.
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            faces.push([a, c, b]);
            faces.push([a, d, c]);
        }
    }
    (rest, faces)
}

/// A cone with its apex at `apex` pointing up (+y), base radius `radius` at `height` below;
/// outward winding. Vertex 0 is the apex.
fn cone(apex: DVec3, radius: f64, height: f64, segments: usize) -> (Vec<DVec3>, Vec<[usize; 3]>) {
    let mut v = vec![apex];
    for k in 0..segments {
        let a = std::f64::consts::TAU * k as f64 / segments as f64;
        v.push(apex + DVec3::new(radius * a.cos(), -height, radius * a.sin()));
    }
    let base = v.len();
    v.push(apex - DVec3::Y * height);
    let mut f = Vec::new();
    for k in 0..segments {
        let (r0, r1) = (1 + k, 1 + (k + 1) % segments);
        f.push([0, r1, r0]);
        f.push([base, r0, r1]);
    }
    (v, f)
}

fn face_normal(x: &[DVec3], f: [usize; 3]) -> DVec3 {
    (x[f[1]] - x[f[0]]).cross(x[f[2]] - x[f[0]]).normalize()
}

#[test]
fn sheet_and_cone_are_wound_outward() {
    let (x, faces) = sheet(2, 1.0);
    for f in &faces {
        assert!(face_normal(&x, *f).dot(DVec3::Y) > 0.999);
    }
    let (v, f) = cone(DVec3::ZERO, 0.1, 0.2, 6);
    let centre = DVec3::new(0.0, -0.1, 0.0);
    for t in &f {
        let c = (v[t[0]] + v[t[1]] + v[t[2]]) / 3.0;
        assert!(face_normal(&v, *t).dot(c - centre) > 0.0, "{t:?}");
    }
}

/// Deterministic numbers in [-1, 1).
struct Noise(u64);
impl Noise {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    fn vec(&mut self, s: f64) -> DVec3 {
        DVec3::new(self.next(), self.next(), self.next()) * s
    }
}

#[test]
fn face_penalty_gradient_and_hessian_match_finite_differences() {
    let mut noise = Noise(0x5eed_f00d);
    for trial in 0..20 {
        let x: [DVec3; 3] = [
            DVec3::new(0.0, 0.0, 0.0) + noise.vec(3e-3),
            DVec3::new(0.05, 0.0, 0.0) + noise.vec(3e-3),
            DVec3::new(0.0, 0.0, 0.05) + noise.vec(3e-3),
        ];
        let b0 = 0.2 + 0.3 * (noise.next() + 1.0) / 2.0;
        let b1 = 0.1 + 0.3 * (noise.next() + 1.0) / 2.0;
        let b = [b0, b1, 1.0 - b0 - b1];
        let m = (DVec3::new(0.0, -1.0, 0.0) + noise.vec(0.2)).normalize();
        // Body point 0..1.5 mm on the required side: inside the margin, penalty active.
        let depth = 0.75e-3 * (noise.next() + 1.0);
        let c = FaceContact {
            face: 0,
            body_point: x[0] * b[0] + x[1] * b[1] + x[2] * b[2] + m * depth,
            barycentric: b,
            normal: m,
        };
        assert!((c.distance(&x) - depth).abs() < 1e-12);
        let e0 = PENALTY.face_energy(&x, &c);
        assert!((e0 - PENALTY.weight * (PENALTY.margin - depth).powi(3)).abs() < 1e-12 * e0);
        let g = PENALTY.face_gradient(&x, &c);
        let h = 1e-7;
        for v in 0..3 {
            for a in 0..3 {
                let (mut xp, mut xm) = (x, x);
                xp[v][a] += h;
                xm[v][a] -= h;
                let fd = (PENALTY.face_energy(&xp, &c) - PENALTY.face_energy(&xm, &c)) / (2.0 * h);
                let scale = g.iter().map(|q| q.length()).fold(0.0, f64::max);
                assert!(
                    (g[v][a] - fd).abs() <= 1e-6 * scale,
                    "trial {trial}: dE/dx[{v}][{a}] {} vs fd {fd}",
                    g[v][a]
                );
                // Column (v, a) of the Hessian: blocks (k, v) = b_k b_v H_core.
                let gp = PENALTY.face_gradient(&xp, &c);
                let gm = PENALTY.face_gradient(&xm, &c);
                let core = PENALTY.face_hessian_core(&x, &c);
                let hscale = core
                    .to_cols_array()
                    .iter()
                    .fold(0.0f64, |s, q| s.max(q.abs()));
                for k in 0..3 {
                    let fd_col = (gp[k] - gm[k]) / (2.0 * h);
                    let an = core.col(a) * (b[k] * b[v]);
                    assert!(
                        (fd_col - an).length() <= 1e-5 * hscale,
                        "trial {trial}: d²E/dx[{k}]dx[{v}][{a}] {an:?} vs fd {fd_col:?}"
                    );
                }
            }
        }
    }
    // Outside the margin the term is exactly zero, with zero derivatives.
    let x = [DVec3::ZERO, DVec3::X * 0.05, DVec3::Z * 0.05];
    let far = FaceContact {
        face: 0,
        body_point: DVec3::new(0.01, -3e-3, 0.01),
        barycentric: [0.6, 0.2, 0.2],
        normal: -DVec3::Y,
    };
    assert_eq!(PENALTY.face_energy(&x, &far), 0.0);
    assert_eq!(PENALTY.face_gradient(&x, &far), [DVec3::ZERO; 3]);
    assert_eq!(PENALTY.face_hessian_core(&x, &far), glam::DMat3::ZERO);
}

/// The face contacts' share of a step's energy, gradient and Hessian: their assembly into the
/// potential (scattered to the right vertices, Hessian blocks in the right slots) against finite
/// differences of the potential with and without them.
#[test]
fn face_contacts_assemble_into_the_step_potential() {
    let (rest, faces) = sheet(3, 0.15);
    let model = ClothModel::new(rest.clone(), faces.clone(), &Material::default(), false).unwrap();
    let n = rest.len();
    let mut noise = Noise(42);
    let x: Vec<DVec3> = rest.iter().map(|p| *p + noise.vec(1e-3)).collect();
    let mut face_contacts = Vec::new();
    for (fi, f) in faces.iter().enumerate().step_by(2) {
        let b = [0.5, 0.3, 0.2];
        let xb = x[f[0]] * b[0] + x[f[1]] * b[1] + x[f[2]] * b[2];
        let m = -face_normal(&x, *f);
        face_contacts.push(FaceContact {
            face: fi,
            body_point: xb + m * (1e-3 * (noise.next() + 1.0)),
            barycentric: b,
            normal: m,
        });
    }
    let without = StepProblem {
        model: &model,
        inertia_target: x.iter().map(|p| *p + noise.vec(1e-4)).collect(),
        dt: 1.0 / 30.0,
        gravity: 9.81,
        penalty: PENALTY,
        contacts: vec![None; n],
        face_contacts: Vec::new(),
        friction: vec![None; n],
        free: vec![true; n],
    };
    let with = StepProblem {
        face_contacts,
        ..without.clone()
    };
    let (tw, to) = (with.terms(&x), without.terms(&x));
    let direct: f64 = with.face_contact_energy(&x);
    assert!(direct > 0.0);
    assert!((tw.collision - to.collision - direct).abs() < 1e-12 * direct);
    assert_eq!(tw.stretch, to.stretch);

    // Gradient difference vs central differences of the energy difference.
    let grad_diff = |y: &[DVec3]| {
        let (mut a, mut b) = (vec![DVec3::ZERO; n], vec![DVec3::ZERO; n]);
        with.gradient(y, &mut a);
        without.gradient(y, &mut b);
        a.iter().zip(&b).map(|(p, q)| *p - *q).collect::<Vec<_>>()
    };
    let g = grad_diff(&x);
    let h = 1e-7;
    let gscale = g.iter().map(|v| v.length()).fold(0.0, f64::max);
    assert!(gscale > 0.0);
    for v in 0..n {
        for a in 0..3 {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[v][a] += h;
            xm[v][a] -= h;
            let fd = (with.energy(&xp) - without.energy(&xp) - with.energy(&xm)
                + without.energy(&xm))
                / (2.0 * h);
            assert!(
                (g[v][a] - fd).abs() <= 1e-5 * gscale,
                "vertex {v} axis {a}: {} vs fd {fd}",
                g[v][a]
            );
        }
    }
    // Hessian difference times random directions vs differences of the gradient difference.
    let (mut hw, mut ho) = (model.hessian_storage(), model.hessian_storage());
    with.hessian(&x, &mut hw, Projection::None);
    without.hessian(&x, &mut ho, Projection::None);
    for _ in 0..3 {
        let dir: Vec<DVec3> = (0..n).map(|_| noise.vec(1.0)).collect();
        let (mut a, mut b) = (vec![DVec3::ZERO; n], vec![DVec3::ZERO; n]);
        hw.mul_free(&dir, &vec![true; n], &mut a);
        ho.mul_free(&dir, &vec![true; n], &mut b);
        let xp: Vec<DVec3> = x.iter().zip(&dir).map(|(p, d)| *p + *d * h).collect();
        let xm: Vec<DVec3> = x.iter().zip(&dir).map(|(p, d)| *p - *d * h).collect();
        let (gp, gm) = (grad_diff(&xp), grad_diff(&xm));
        let fd: Vec<DVec3> = gp
            .iter()
            .zip(&gm)
            .map(|(p, q)| (*p - *q) / (2.0 * h))
            .collect();
        let an: Vec<DVec3> = a.iter().zip(&b).map(|(p, q)| *p - *q).collect();
        let scale = fd.iter().map(|v| v.length()).fold(0.0, f64::max);
        assert!(scale > 0.0);
        for i in 0..n {
            assert!(
                (an[i] - fd[i]).length() <= 1e-4 * scale,
                "H·d at vertex {i}: {:?} vs fd {:?}",
                an[i],
                fd[i]
            );
        }
        // PSD: dᵀ H_face d ≥ 0.
        let quad: f64 = an.iter().zip(&dir).map(|(p, d)| p.dot(*d)).sum();
        assert!(quad >= -1e-9 * scale, "dᵀHd = {quad}");
    }
}

/// Signed distance of `p` to the sheet `x` along +y above/below the point of the sheet nearest
/// in (x, z): positive when `p` is above the sheet.
fn height_above_sheet(p: DVec3, x: &[DVec3], faces: &[[usize; 3]]) -> f64 {
    let mesh = pica::geometry::Mesh::new(
        x.iter().map(|q| q.as_vec3()).collect(),
        faces.iter().map(|f| f.map(|v| v as u32)).collect(),
    )
    .unwrap();
    let cp = pica::geometry::closest_point_brute_force(&mesh, p.as_vec3()).unwrap();
    let f = faces[cp.face as usize];
    let q = x[f[0]] * cp.bary[0] as f64 + x[f[1]] * cp.bary[1] as f64 + x[f[2]] * cp.bary[2] as f64;
    (p - q).dot(face_normal(x, f))
}

/// Pushes a sharp cone (apex inside one face of a coarse, edge-pinned sheet) from 2 cm below
/// the sheet to 3 cm above where the sheet was; returns the apex's final height above the sheet.
fn spike_through_sheet(body_vertex_contacts: bool) -> f64 {
    let n = 8;
    let size = 0.3;
    let h = size / n as f64;
    let (rest, faces) = sheet(n, size);
    let pinned: Vec<usize> = (0..rest.len())
        .filter(|&v| {
            let (i, j) = (v % (n + 1), v / (n + 1));
            i == 0 || j == 0 || i == n || j == n
        })
        .collect();
    let model = ClothModel::new(rest.clone(), faces.clone(), &Material::default(), false).unwrap();
    let config = SolverConfig {
        body_vertex_contacts,
        friction: 0.0,
        ..SolverConfig::default()
    };
    let mut sim = ClothSimulator::new(model, config, pinned).unwrap();
    // Centroid of the triangle (3,3)–(4,4)–(4,3): 1.5 cm or more from every cloth vertex.
    let apex_xz = DVec3::new((3.0 + 2.0 / 3.0) * h, 0.0, (3.0 + 1.0 / 3.0) * h);
    let frames = 10;
    let at = |t: usize| {
        let y = -0.02 + 0.05 * t as f64 / frames as f64;
        cone(apex_xz + DVec3::Y * y, 0.01, 0.1, 12)
    };
    let (_, body_faces) = at(0);
    for t in 0..frames {
        let (start, _) = at(t);
        let (end, _) = at(t + 1);
        let r = sim
            .step(
                Some(BodyStep {
                    faces: &body_faces,
                    start: &start,
                    end: &end,
                }),
                None,
            )
            .unwrap();
        assert!(r.converged, "frame {t} did not converge: {r:?}");
    }
    let (end, _) = at(frames);
    height_above_sheet(end[0], sim.positions(), &faces)
}

#[test]
fn a_body_spike_stays_below_the_sheet_and_goes_through_without_the_term() {
    let eps = SolverConfig::default().collision_margin;
    let with = spike_through_sheet(true);
    assert!(
        with <= -0.5 * eps,
        "apex {with:e} m above the sheet with body-vertex contacts (want ≤ {:e})",
        -0.5 * eps
    );
    let without = spike_through_sheet(false);
    eprintln!("apex height above the sheet: {with:e} m with, {without:e} m without");
    assert!(
        without > 0.01,
        "negative control: without body-vertex contacts the apex should cut through, \
         it is {without:e} m above the sheet"
    );
}

#[test]
fn the_switch_is_on_by_default_and_read_from_toml() {
    assert!(SolverConfig::default().body_vertex_contacts);
    let path = std::path::Path::new("cloth.toml");
    let off: ClothSimConfig =
        pica::config::parse_config(path, "[solver]\nbody_vertex_contacts = false\n", &[]).unwrap();
    assert!(!off.solver.body_vertex_contacts);
    let bad = pica::config::parse_config::<ClothSimConfig>(
        path,
        "[solver]\nbody_vertex_contacts = \"yes\"\n",
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(
        bad.contains("body_vertex_contacts") && bad.contains("cloth.toml"),
        "{bad}"
    );
}

mod metric {
    use super::{cone, sheet};
    use glam::DVec3;
    use pica::cloth::eval::{BodySequence, EvalConfig, EvalSequence, evaluate};
    use pica::cloth::solver::contact::body_vertex_penetration_fraction;

    /// A static sheet and a cone whose apex rises through one of its faces: HOOD's vertex
    /// fraction sees nothing (no cloth vertex is near the cone), the face-based fraction counts
    /// the apex once it is above the sheet.
    #[test]
    fn face_metric_sees_a_spike_through_a_face_that_the_vertex_metric_misses() {
        let n = 8;
        let h = 0.3 / n as f64;
        let (rest, faces) = sheet(n, 0.3);
        let apex = DVec3::new((3.0 + 2.0 / 3.0) * h, 0.0, (3.0 + 1.0 / 3.0) * h);
        let heights = [-0.01, -0.005, -0.003, 0.004, 0.02];
        let (_, body_faces) = cone(apex, 0.01, 0.1, 12);
        let seq = EvalSequence {
            rest: rest.clone(),
            cloth_faces: faces.iter().map(|f| f.map(|v| v as u32)).collect(),
            cloth: vec![rest.clone(); heights.len()],
            body: Some(BodySequence {
                frames: heights
                    .iter()
                    .map(|&y| cone(apex + DVec3::Y * y, 0.01, 0.1, 12).0)
                    .collect(),
                faces: body_faces.iter().map(|f| f.map(|v| v as u32)).collect(),
            }),
            material: None,
            pinned: vec![],
        };
        let report = evaluate(&seq, &EvalConfig::default(), |_| {}).unwrap();
        let face: Vec<f64> = report
            .frames
            .iter()
            .map(|f| f.body_vertex_penetration_fraction)
            .collect();
        // Frames t = 2, 3, 4 (apex 3 mm below, 4 mm above, 2 cm above); only the apex counts.
        assert_eq!(face, vec![0.0, 1.0, 1.0]);
        assert!(report.frames.iter().all(|f| f.penetration_fraction == 0.0));
        assert!((report.mean.body_vertex_penetration_fraction - 2.0 / 3.0).abs() < 1e-12);
        let table = report.table();
        assert!(
            table.contains("body_pen") && table.contains("penetration"),
            "{table}"
        );
        let dir = std::env::temp_dir().join(format!("pica-cc-metric-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("eval.json");
        report.write_json(&path).unwrap();
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(json["frames"][1]["body_vertex_penetration_fraction"], 1.0);
        assert_eq!(json["frames"][1]["penetration_fraction"], 0.0);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn body_vertices_beside_the_cloth_or_far_away_are_not_counted() {
        let (rest, faces) = sheet(4, 0.2);
        // Apex just above the sheet level but 2 cm outside its edge: beside, not over it.
        let (beside, bf) = cone(DVec3::new(-0.02, 1e-3, 0.1), 0.01, 0.1, 8);
        assert_eq!(
            body_vertex_penetration_fraction(&rest, &faces, &beside, &bf, 0.05, 1e-3).unwrap(),
            (0.0, 0)
        );
        // Apex 10 cm above the middle: outside the search radius.
        let (far, bf) = cone(DVec3::new(0.1, 0.1, 0.1), 0.01, 0.02, 8);
        assert_eq!(
            body_vertex_penetration_fraction(&rest, &faces, &far, &bf, 0.05, 1e-3).unwrap(),
            (0.0, 0)
        );
        // Apex 1 cm below the middle: counted, on the right side.
        let (below, bf) = cone(DVec3::new(0.11, -0.01, 0.09), 0.01, 0.1, 8);
        assert_eq!(
            body_vertex_penetration_fraction(&rest, &faces, &below, &bf, 0.05, 1e-3).unwrap(),
            (0.0, 1)
        );
        // Flipping the cloth's winding does not change the answer (the side comes from the
        // body normal, not the cloth's orientation).
        let flipped: Vec<[usize; 3]> = faces.iter().map(|f| [f[0], f[2], f[1]]).collect();
        let (above, bf) = cone(DVec3::new(0.11, 0.005, 0.09), 0.01, 0.1, 8);
        for fs in [&faces, &flipped] {
            assert_eq!(
                body_vertex_penetration_fraction(&rest, fs, &above, &bf, 0.05, 1e-3).unwrap(),
                (1.0, 1)
            );
        }
    }
}
