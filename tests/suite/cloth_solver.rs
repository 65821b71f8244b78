//! The implicit cloth solver: element gradients and Hessians against finite differences, the
//! SPD projection, the linear solver, and the built-in scenes (settling, draping, convergence).

// Index loops mirror the matrix equations being checked.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;
use pica::cloth::Material;
use pica::cloth::solver::contact::{Contact, FrictionAnchor, Penalty};
use pica::cloth::solver::linalg::{BlockSparse, pcg, project_psd, symmetric_eigen};
use pica::cloth::solver::stvk::Projection;
use pica::cloth::solver::{ClothModel, SolverConfig, StepProblem};
use pica::cloth::solver::{bending, stvk, topology};

/// Deterministic uniform numbers in [-1, 1) (xorshift), so failures reproduce.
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

/// Central-difference gradient of `f` at `x` (`n` points).
fn fd_gradient<const N: usize>(
    x: &[DVec3; N],
    h: f64,
    f: impl Fn(&[DVec3; N]) -> f64,
) -> [DVec3; N] {
    let mut g = [DVec3::ZERO; N];
    for v in 0..N {
        for a in 0..3 {
            let mut xp = *x;
            let mut xm = *x;
            xp[v][a] += h;
            xm[v][a] -= h;
            g[v][a] = (f(&xp) - f(&xm)) / (2.0 * h);
        }
    }
    g
}

fn assert_close_vecs(a: &[DVec3], b: &[DVec3], rel: f64, what: &str) {
    let scale = b.iter().map(|v| v.length()).fold(0.0, f64::max).max(1e-300);
    for (i, (p, q)) in a.iter().zip(b).enumerate() {
        assert!(
            (*p - *q).length() <= rel * scale,
            "{what}: entry {i}: analytic {p:?} vs finite difference {q:?} (scale {scale:e})"
        );
    }
}

fn rest_triangle() -> [DVec3; 3] {
    [
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(0.011, 0.001, 0.002),
        DVec3::new(0.003, 0.0, 0.012),
    ]
}

#[test]
fn stvk_is_zero_at_rest_and_invariant_to_rigid_motion() {
    let rest = rest_triangle();
    let fr = stvk::FaceRest::new(rest).unwrap();
    let m = Material::default();
    let (mu, la, h) = (m.lame_mu as f64, m.lame_lambda as f64, 4.7e-4);
    assert!(stvk::energy(&rest, &fr, mu, la, h).abs() < 1e-18);
    assert!(
        stvk::gradient(&rest, &fr, mu, la, h)
            .iter()
            .all(|g| g.length() < 1e-12)
    );
    let rot = glam::DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
    let moved = rest.map(|p| rot * p + DVec3::new(0.3, -1.0, 2.0));
    assert!(stvk::energy(&moved, &fr, mu, la, h).abs() < 1e-15);
    // Uniform stretch by s in the plane: G = ½(s²−1) I, ψ = (μ·2 + ½λ·4) g² with g = ½(s²−1).
    let s = 1.1;
    let stretched = rest.map(|p| p * s);
    let g = 0.5 * (s * s - 1.0);
    let expected = fr.area * h * (2.0 * mu * g * g + 2.0 * la * g * g);
    let e = stvk::energy(&stretched, &fr, mu, la, h);
    assert!(
        (e - expected).abs() <= 1e-10 * expected,
        "{e} vs {expected}"
    );
}

#[test]
fn stvk_gradient_and_hessian_match_finite_differences() {
    let rest = rest_triangle();
    let fr = stvk::FaceRest::new(rest).unwrap();
    let (mu, la, h) = (23600.0, 44400.0, 4.7e-4);
    let mut noise = Noise(7);
    for _ in 0..5 {
        let x = rest.map(|p| p * 1.05 + noise.vec(1.5e-3));
        let g = stvk::gradient(&x, &fr, mu, la, h);
        let fd = fd_gradient(&x, 1e-7, |y| stvk::energy(y, &fr, mu, la, h));
        assert_close_vecs(&g, &fd, 1e-6, "stvk gradient");
        let hess = stvk::hessian(&x, &fr, mu, la, h, Projection::None);
        for j in 0..9 {
            let d = 1e-7;
            let mut xp = x;
            let mut xm = x;
            xp[j / 3][j % 3] += d;
            xm[j / 3][j % 3] -= d;
            let gp = stvk::gradient(&xp, &fr, mu, la, h);
            let gm = stvk::gradient(&xm, &fr, mu, la, h);
            let col: Vec<DVec3> = (0..3).map(|v| (gp[v] - gm[v]) / (2.0 * d)).collect();
            let ana: Vec<DVec3> = (0..3)
                .map(|v| DVec3::new(hess[3 * v][j], hess[3 * v + 1][j], hess[3 * v + 2][j]))
                .collect();
            assert_close_vecs(&ana, &col, 1e-5, "stvk hessian column");
        }
    }
}

#[test]
fn stvk_projected_hessian_is_psd_and_unchanged_where_already_psd() {
    let rest = rest_triangle();
    let fr = stvk::FaceRest::new(rest).unwrap();
    let (mu, la, h) = (23600.0, 44400.0, 4.7e-4);
    // Compressed triangle: the exact Hessian is indefinite.
    let squeezed = rest.map(|p| p * 0.7);
    let exact = stvk::hessian(&squeezed, &fr, mu, la, h, Projection::None);
    let (ev, _) = symmetric_eigen(&exact);
    assert!(
        ev.iter().any(|&l| l < -1e-6),
        "compression gives negative curvature: {ev:?}"
    );
    let mut noise = Noise(17);
    for projection in [Projection::StressClamp, Projection::Eigen] {
        // Uniform compression and mixed (compressed one way, stretched the other) states.
        for x in [
            squeezed,
            rest.map(|p| DVec3::new(p.x * 0.8, p.y, p.z * 1.1)),
        ] {
            let x = x.map(|p| p + noise.vec(2e-4));
            let proj = stvk::hessian(&x, &fr, mu, la, h, projection);
            let (ev, _) = symmetric_eigen(&proj);
            let top = ev.iter().cloned().fold(0.0, f64::max);
            assert!(
                ev.iter().all(|&l| l >= -1e-9 * top),
                "{projection:?}: projected eigenvalues {ev:?}"
            );
        }
        // Stretched: already PSD, projection must not change it.
        let stretched = rest.map(|p| p * 1.2);
        let a = stvk::hessian(&stretched, &fr, mu, la, h, Projection::None);
        let b = stvk::hessian(&stretched, &fr, mu, la, h, projection);
        let scale = a.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
        for i in 0..9 {
            for j in 0..9 {
                assert!((a[i][j] - b[i][j]).abs() <= 1e-9 * scale, "{projection:?}");
            }
        }
    }
}

#[test]
fn jacobi_eigen_reconstructs_and_projection_clamps() {
    let mut noise = Noise(3);
    let mut m = [[0.0; 6]; 6];
    for i in 0..6 {
        for j in 0..=i {
            let v = noise.next();
            m[i][j] = v;
            m[j][i] = v;
        }
    }
    let (ev, q) = symmetric_eigen(&m);
    for i in 0..6 {
        for j in 0..6 {
            let r: f64 = (0..6).map(|k| q[i][k] * ev[k] * q[j][k]).sum();
            assert!((r - m[i][j]).abs() < 1e-10);
            let o: f64 = (0..6).map(|k| q[k][i] * q[k][j]).sum();
            assert!((o - if i == j { 1.0 } else { 0.0 }).abs() < 1e-10);
        }
    }
    let trace: f64 = (0..6).map(|i| m[i][i]).sum();
    assert!((ev.iter().sum::<f64>() - trace).abs() < 1e-10);
    let neg = ev.iter().filter(|&&l| l < 0.0).count();
    let mut p = m;
    assert_eq!(project_psd(&mut p), neg);
    let (ev2, _) = symmetric_eigen(&p);
    let mut pos: Vec<f64> = ev.iter().cloned().filter(|&l| l > 0.0).collect();
    let mut got: Vec<f64> = ev2.iter().cloned().filter(|&l| l > 1e-9).collect();
    pos.sort_by(f64::total_cmp);
    got.sort_by(f64::total_cmp);
    assert_eq!(pos.len(), got.len());
    for (a, b) in pos.iter().zip(&got) {
        assert!((a - b).abs() < 1e-9);
    }
}

fn hinge_config(fold: f64) -> [DVec3; 4] {
    // Edge along x; o0 on +z side, o1 folded by `fold` radians about the edge.
    let o1 = DVec3::new(0.004, -0.01 * fold.sin(), -0.01 * fold.cos());
    [
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(0.012, 0.0, 0.0),
        DVec3::new(0.005, 0.0, 0.011),
        o1,
    ]
}

#[test]
fn dihedral_angle_matches_the_construction_and_its_gradient_matches_fd() {
    // Faces (e0, e1, o0) and (e1, e0, o1) with consistent winding.
    for fold in [0.0, 0.3, -0.8, 1.5] {
        let x = hinge_config(fold);
        let t = bending::angle(&x);
        assert!(
            (t.abs() - fold.abs()).abs() < 1e-12,
            "angle {t} for fold {fold}"
        );
        let g = bending::angle_gradient(&x);
        let fd = fd_gradient(&x, 1e-8, bending::angle);
        assert_close_vecs(&g, &fd, 1e-5, "dihedral angle gradient");
    }
}

#[test]
fn bending_energy_gradient_and_gauss_newton_hessian() {
    let faces = vec![[0usize, 1, 2], [1, 0, 3]];
    let rest = hinge_config(0.4);
    let hs = topology::oriented_hinges(&rest, &faces).unwrap();
    assert_eq!(hs.len(), 1);
    assert_eq!(hs[0].vertices, [0, 1, 2, 3]);
    // The orientation follows face 0's winding whichever way the faces list the edge.
    let flipped = topology::oriented_hinges(&rest, &[[2, 0, 1], [3, 1, 0]]).unwrap();
    assert_eq!(flipped[0].vertices, [0, 1, 2, 3]);
    let swapped = topology::oriented_hinges(&rest, &[[1, 0, 3], [0, 1, 2]]).unwrap();
    assert_eq!(swapped[0].vertices, [1, 0, 3, 2]);
    let areas: Vec<f64> = faces
        .iter()
        .map(|f| {
            0.5 * (rest[f[1]] - rest[f[0]])
                .cross(rest[f[2]] - rest[f[0]])
                .length()
        })
        .collect();
    let curved = bending::HingeRest::new(&hs[0], &rest, &areas, false);
    let flat = bending::HingeRest::new(&hs[0], &rest, &areas, true);
    let k = 3.96e-5;
    // Rest angle from the rest mesh: zero energy at rest; HOOD's flat rest: k l²θ²/(8(A0+A1)).
    assert!(bending::energy(&rest, &curved, k).abs() < 1e-20);
    let l = 0.012;
    let expected = k * l * l * 0.4f64.powi(2) / (8.0 * (areas[0] + areas[1]));
    let e = bending::energy(&rest, &flat, k);
    assert!((e - expected).abs() < 1e-9 * expected, "{e} vs {expected}");
    let mut noise = Noise(11);
    for _ in 0..4 {
        let x = rest.map(|p| p + noise.vec(1e-3));
        for hr in [&curved, &flat] {
            let g = bending::gradient(&x, hr, k);
            let fd = fd_gradient(&x, 1e-8, |y| bending::energy(y, hr, k));
            assert_close_vecs(&g, &fd, 1e-5, "bending gradient");
        }
    }
    // At θ = θ̄ (rest mesh moved rigidly) the residual vanishes and Gauss–Newton is exact.
    let rot = glam::DQuat::from_axis_angle(DVec3::Y, 0.5);
    let x = rest.map(|p| rot * p);
    let h = bending::hessian_gauss_newton(&x, &curved, k);
    for j in 0..12 {
        let d = 1e-7;
        let mut xp = x;
        let mut xm = x;
        xp[j / 3][j % 3] += d;
        xm[j / 3][j % 3] -= d;
        let gp = bending::gradient(&xp, &curved, k);
        let gm = bending::gradient(&xm, &curved, k);
        let col: Vec<DVec3> = (0..4).map(|v| (gp[v] - gm[v]) / (2.0 * d)).collect();
        let ana: Vec<DVec3> = (0..4)
            .map(|v| DVec3::new(h[3 * v][j], h[3 * v + 1][j], h[3 * v + 2][j]))
            .collect();
        let scale = h.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
        for (p, q) in ana.iter().zip(&col) {
            assert!(
                (*p - *q).length() <= 1e-4 * scale,
                "bending hessian at rest angle, column {j}: {p:?} vs {q:?} (scale {scale:e})"
            );
        }
    }
}

#[test]
fn collision_penalty_is_zero_outside_margin_and_matches_fd_inside() {
    let c = Contact {
        point: DVec3::new(0.1, 0.2, 0.3),
        normal: DVec3::new(1.0, 2.0, -0.5).normalize(),
    };
    let p = Penalty {
        weight: 5e5,
        margin: 2e-3,
    };
    let outside = c.point + c.normal * 2.5e-3 + DVec3::new(0.0, 0.0, 0.0);
    assert_eq!(p.energy(outside, &c), 0.0);
    assert_eq!(p.gradient(outside, &c), DVec3::ZERO);
    // Inside: d = −1 mm → E = w (3 mm)³.
    let inside = c.point - c.normal * 1e-3;
    let e = p.energy(inside, &c);
    assert!((e - 5e5 * 27e-9).abs() < 1e-12, "{e}");
    for x in [
        inside,
        c.point + c.normal * 1.2e-3 + DVec3::new(0.01, 0.0, 0.0),
    ] {
        let fd = fd_gradient(&[x], 1e-7, |y| p.energy(y[0], &c));
        assert_close_vecs(&[p.gradient(x, &c)], &fd, 1e-6, "collision gradient");
        let h = p.hessian(x, &c);
        let fdh = fd_gradient(&[x], 1e-7, |y| p.gradient(y[0], &c).dot(DVec3::X));
        assert_close_vecs(&[h.row(0)], &fdh, 1e-6, "collision hessian row");
    }
}

#[test]
fn friction_gradient_and_hessian_match_fd_in_both_regimes() {
    let f = FrictionAnchor {
        anchor: DVec3::new(0.0, 0.1, 0.0),
        normal: DVec3::new(0.2, 1.0, 0.1).normalize(),
        scale: 0.3,
        slip: 1e-4,
    };
    for x in [
        f.anchor + DVec3::new(3e-5, 1e-3, -2e-5), // static (|u| < ε_v)
        f.anchor + DVec3::new(4e-3, 0.0, 1e-3),   // sliding
    ] {
        let fd = fd_gradient(&[x], 1e-9, |y| f.energy(y[0]));
        assert_close_vecs(&[f.gradient(x)], &fd, 1e-5, "friction gradient");
        let h = f.hessian(x);
        for (a, axis) in [DVec3::X, DVec3::Y, DVec3::Z].into_iter().enumerate() {
            let fdh = fd_gradient(&[x], 1e-9, |y| f.gradient(y[0]).dot(axis));
            assert_close_vecs(&[h.row(a)], &fdh, 1e-4, "friction hessian row");
        }
        // No force along the normal.
        assert!(f.gradient(x).dot(f.normal).abs() < 1e-12);
    }
    // Sliding: the force magnitude is μλ.
    let x = f.anchor + DVec3::new(4e-3, 0.0, 1e-3);
    assert!((f.gradient(x).length() - 0.3).abs() < 1e-12);
}

#[test]
fn pcg_solves_a_block_system_with_pinned_rows() {
    // A 1-D chain Laplacian + identity, blocks 3×3; row 0 pinned.
    let n = 30;
    let mut a = BlockSparse::with_pattern(n, (0..n - 1).map(|i| (i, i + 1)));
    for i in 0..n {
        a.add_diagonal(i, glam::DMat3::from_diagonal(DVec3::new(3.0, 2.5, 4.0)));
        if i + 1 < n {
            let s = a.slot(i, i + 1).unwrap();
            a.add_at(s, glam::DMat3::IDENTITY * -1.0);
            let s = a.slot(i + 1, i).unwrap();
            a.add_at(s, glam::DMat3::IDENTITY * -1.0);
        }
    }
    let mut free = vec![true; n];
    free[0] = false;
    let mut noise = Noise(9);
    let b: Vec<DVec3> = (0..n).map(|_| noise.vec(1.0)).collect();
    let mut x = vec![DVec3::ZERO; n];
    let out = pcg(&a, &b, &free, 1e-12, 500, &mut x);
    assert!(out.relative_residual <= 1e-12 && !out.hit_negative_curvature);
    assert_eq!(x[0], DVec3::ZERO);
    let mut ax = vec![DVec3::ZERO; n];
    a.mul_free(&x, &free, &mut ax);
    for i in 1..n {
        assert!((ax[i] - b[i]).length() < 1e-10);
    }
}

/// A small curved patch (rest not flat), used to check the assembled potential.
fn patch_model() -> ClothModel {
    let n = 4;
    let mut pos = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (u, v) = (i as f64 * 0.02, j as f64 * 0.02);
            pos.push(DVec3::new(u, 0.5 + 2.0 * (u - 0.04) * (v - 0.04), v));
        }
    }
    let mut faces = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let a = j * (n + 1) + i;
            faces.push([a, a + n + 1, a + 1]);
            faces.push([a + 1, a + n + 1, a + n + 2]);
        }
    }
    ClothModel::new(pos, faces, &Material::default(), false).unwrap()
}

#[test]
fn assembled_potential_gradient_and_hessian_match_fd() {
    let model = patch_model();
    let n = model.vertex_count();
    let mut noise = Noise(21);
    let x: Vec<DVec3> = model
        .rest
        .iter()
        .map(|p| *p * 1.03 + noise.vec(1e-3))
        .collect();
    let mut contacts = vec![None; n];
    let mut friction = vec![None; n];
    for i in (0..n).step_by(3) {
        contacts[i] = Some(Contact {
            point: x[i] - DVec3::Y * 1e-3,
            normal: DVec3::Y,
        });
        friction[i] = Some(FrictionAnchor {
            anchor: x[i] + noise.vec(2e-4),
            normal: DVec3::Y,
            scale: 0.01,
            slip: 1e-4,
        });
    }
    let problem = StepProblem {
        model: &model,
        inertia_target: x.iter().map(|p| *p + noise.vec(5e-4)).collect(),
        dt: 1.0 / 30.0,
        gravity: 9.81,
        penalty: Penalty {
            weight: 5e5,
            margin: 2e-3,
        },
        contacts,
        face_contacts: Vec::new(),
        friction,
        free: vec![true; n],
    };
    let mut g = vec![DVec3::ZERO; n];
    problem.gradient(&x, &mut g);
    let d = 1e-7;
    let mut fd = vec![DVec3::ZERO; n];
    for i in 0..n {
        for a in 0..3 {
            let mut xp = x.clone();
            let mut xm = x.clone();
            xp[i][a] += d;
            xm[i][a] -= d;
            fd[i][a] = (problem.energy(&xp) - problem.energy(&xm)) / (2.0 * d);
        }
    }
    assert_close_vecs(&g, &fd, 1e-5, "potential gradient");
    // Hessian-vector product against the directional derivative of the gradient. Bending is
    // Gauss–Newton, so use the flat-stiffness-free check: compare with bending off.
    let mut no_bend = model.clone();
    no_bend.material.bending = 0.0;
    let problem = StepProblem {
        model: &no_bend,
        ..problem
    };
    let mut h = no_bend.hessian_storage();
    problem.hessian(&x, &mut h, Projection::None);
    let dir: Vec<DVec3> = (0..n).map(|_| noise.vec(1.0)).collect();
    let mut hv = vec![DVec3::ZERO; n];
    h.mul_free(&dir, &vec![true; n], &mut hv);
    let e = 1e-7;
    let xp: Vec<DVec3> = x.iter().zip(&dir).map(|(a, b)| *a + *b * e).collect();
    let xm: Vec<DVec3> = x.iter().zip(&dir).map(|(a, b)| *a - *b * e).collect();
    let (mut gp, mut gm) = (vec![DVec3::ZERO; n], vec![DVec3::ZERO; n]);
    problem.gradient(&xp, &mut gp);
    problem.gradient(&xm, &mut gm);
    let fdv: Vec<DVec3> = gp
        .iter()
        .zip(&gm)
        .map(|(a, b)| (*a - *b) / (2.0 * e))
        .collect();
    assert_close_vecs(&hv, &fdv, 1e-5, "potential hessian-vector product");
}

#[test]
fn inertia_vanishes_at_the_ballistic_prediction() {
    let model = patch_model();
    let n = model.vertex_count();
    let mut noise = Noise(2);
    let target: Vec<DVec3> = model.rest.iter().map(|p| *p + noise.vec(1e-2)).collect();
    let problem = StepProblem {
        model: &model,
        inertia_target: target.clone(),
        dt: 1.0 / 30.0,
        gravity: 9.81,
        penalty: Penalty {
            weight: 5e5,
            margin: 2e-3,
        },
        contacts: vec![None; n],
        face_contacts: Vec::new(),
        friction: vec![None; n],
        free: vec![true; n],
    };
    let t = problem.terms(&target);
    assert_eq!(t.inertia, 0.0);
    let expected_gravity: f64 = model
        .masses
        .iter()
        .zip(&target)
        .map(|(m, x)| m * 9.81 * x.y)
        .sum();
    assert!((t.gravity - expected_gravity).abs() < 1e-15);
    // Lumped masses sum to density × total rest area.
    let area: f64 = model.face_rest.iter().map(|f| f.area).sum();
    let mass: f64 = model.masses.iter().sum();
    assert!((mass - 0.20022 * area).abs() < 1e-7 * mass);
    let _ = SolverConfig::default();
}

mod scenes {
    use super::{Penalty, StepProblem};
    use glam::DVec3;
    use pica::cloth::Material;
    use pica::cloth::scene::{self, Scene, SkirtResolution};
    use pica::cloth::solver::contact::penetration_fraction;
    use pica::cloth::solver::{BodyStep, ClothModel, ClothSimulator, FrameReport, SolverConfig};

    /// Runs `scene` for `frames` frames, returning each frame's report and mechanical energy.
    pub fn run(
        scene: &Scene,
        config: SolverConfig,
        frames: usize,
    ) -> (ClothSimulator, Vec<(FrameReport, f64, Vec<DVec3>)>) {
        let model = ClothModel::new(
            scene.rest.clone(),
            scene.faces.clone(),
            &Material::default(),
            config.flat_rest_bending,
        )
        .unwrap();
        let mut sim = ClothSimulator::new(model, config, scene.pinned.clone()).unwrap();
        let mut out = Vec::new();
        for f in 0..frames {
            let body = scene.body.as_ref().map(|b| BodyStep {
                faces: &b.faces,
                start: &b.frames[f],
                end: &b.frames[f + 1],
            });
            let pins: Option<&[DVec3]> = scene.pin_trajectory.as_ref().map(|p| p[f + 1].as_slice());
            let r = sim.step(body, pins).unwrap();
            let e = sim.mechanical_energy().total();
            out.push((r, e, sim.positions().to_vec()));
        }
        (sim, out)
    }

    fn square_config() -> SolverConfig {
        SolverConfig {
            tolerance: 1e-8,
            ..SolverConfig::default()
        }
    }

    #[test]
    fn pinned_square_settles_symmetrically_with_decreasing_energy() {
        let cells = 12;
        let s = scene::pinned_square(cells, 0.4, 1.0);
        let config = square_config();
        let tol = config.tolerance;
        let (sim, rep) = run(&s, config, 45);
        for (f, (r, _, _)) in rep.iter().enumerate() {
            assert!(r.converged && r.gradient_norm <= tol, "frame {f}: {r:?}");
        }
        // Implicit Euler dissipates: the mechanical energy never rises from frame to frame.
        for (f, w) in rep.windows(2).enumerate() {
            assert!(
                w[1].1 <= w[0].1 + 1e-12 * w[0].1.abs(),
                "frame {}: energy rose from {} to {}",
                f + 1,
                w[0].1,
                w[1].1
            );
        }
        let x = sim.positions();
        let n = cells + 1;
        // Settled: at rest, pinned corners unmoved, centre sagging below them.
        let vmax = sim
            .velocity()
            .iter()
            .map(|v| v.length())
            .fold(0.0, f64::max);
        assert!(vmax < 1e-5, "still moving: {vmax} m/frame");
        for &p in sim.pinned() {
            assert_eq!(x[p], s.rest[p]);
        }
        let centre = x[(n / 2) * n + n / 2];
        assert!(centre.y < 1.0 - 0.01, "centre at {centre:?}");
        // Symmetric under x → −x and z → −z (the mesh and the pins are).
        for v in 0..x.len() {
            let m = scene::square_mirror_x(cells, v);
            let mx = DVec3::new(-x[m].x, x[m].y, x[m].z);
            assert!(
                (x[v] - mx).length() < 1e-6,
                "vertex {v}: {:?} vs mirror {mx:?}",
                x[v]
            );
            let (i, j) = (v % n, v / n);
            let mz = x[(cells - j) * n + i];
            let mz = DVec3::new(mz.x, mz.y, -mz.z);
            assert!((x[v] - mz).length() < 1e-6, "vertex {v}: z mirror");
        }
        // Independent equilibrium check: at zero velocity the static forces balance.
        let model = sim.model();
        let nv = x.len();
        let mut free = vec![true; nv];
        for &p in sim.pinned() {
            free[p] = false;
        }
        let problem = StepProblem {
            model,
            inertia_target: x.to_vec(),
            dt: 1.0 / 30.0,
            gravity: 9.81,
            penalty: Penalty {
                weight: 0.0,
                margin: 0.0,
            },
            contacts: vec![None; nv],
            face_contacts: Vec::new(),
            friction: vec![None; nv],
            free,
        };
        let mut g = vec![DVec3::ZERO; nv];
        problem.gradient(x, &mut g);
        for &p in sim.pinned() {
            g[p] = DVec3::ZERO;
        }
        let gn = problem.gradient_norm(&g);
        let weight = model.masses.iter().sum::<f64>() * 9.81 / nv as f64;
        assert!(
            gn < 1e-3 * weight,
            "static residual {gn} vs mean weight {weight}"
        );
    }

    #[test]
    fn skirt_on_moving_capsule_converges_without_penetrating() {
        let frames = 30;
        let s = scene::skirt_on_capsule(
            frames,
            30.0,
            SkirtResolution {
                around: 24,
                rings: 10,
            },
        );
        let config = SolverConfig::default();
        let tol = config.tolerance;
        let (sim, rep) = run(&s, config, frames);
        let body = s.body.as_ref().unwrap();
        let pins = s.pin_trajectory.as_ref().unwrap();
        let mut max_fraction: f64 = 0.0;
        let mut touching = 0;
        for (f, (r, _, x)) in rep.iter().enumerate() {
            assert!(r.converged && r.gradient_norm <= tol, "frame {f}: {r:?}");
            let frac = penetration_fraction(x, &body.frames[f + 1], &body.faces, 1e-3);
            max_fraction = max_fraction.max(frac);
            // Vertices pressed against the body (inside the 2 mm margin + 1 mm).
            let near = penetration_fraction(x, &body.frames[f + 1], &body.faces, 3e-3);
            touching = touching.max((near * x.len() as f64).round() as usize);
            for (k, &p) in sim.pinned().iter().enumerate() {
                assert!((x[p] - pins[f + 1][k]).length() < 1e-12);
            }
        }
        println!("max penetration fraction {max_fraction}, most vertices in contact {touching}");
        assert!(max_fraction < 0.01, "penetration fraction {max_fraction}");
        let most_active = rep.iter().map(|r| r.0.active_contacts).max().unwrap_or(0);
        assert!(
            most_active >= 10,
            "penalty active on {most_active} vertices at most"
        );
        assert!(
            touching >= 10,
            "the body must actually push the skirt ({touching} vertices)"
        );
    }

    #[test]
    fn skirt_without_collision_penetrates() {
        // Negative control for the test above: without the penalty the body passes through.
        let frames = 30;
        let s = scene::skirt_on_capsule(
            frames,
            30.0,
            SkirtResolution {
                around: 24,
                rings: 10,
            },
        );
        let config = SolverConfig {
            collision_weight: 0.0,
            friction: 0.0,
            ..SolverConfig::default()
        };
        let (_, rep) = run(&s, config, frames);
        let body = s.body.as_ref().unwrap();
        let worst = rep
            .iter()
            .enumerate()
            .map(|(f, (_, _, x))| penetration_fraction(x, &body.frames[f + 1], &body.faces, 1e-3))
            .fold(0.0, f64::max);
        assert!(
            worst > 0.02,
            "penetration fraction without collisions {worst}"
        );
    }
}

/// The contact pairing (`solver.contact_pairing`): a slab that sweeps through a cloth patch
/// farther than the cloth's distance to it within one step.
mod pairing {
    use glam::DVec3;
    use pica::cloth::Material;
    use pica::cloth::scene::pinned_square;
    use pica::cloth::solver::{BodyStep, ClothModel, ClothSimulator, ContactPairing, SolverConfig};

    /// An axis-aligned box `[lo, hi]`, outward-wound (12 triangles).
    fn boxed(lo: DVec3, hi: DVec3) -> (Vec<DVec3>, Vec<[usize; 3]>) {
        let v: Vec<DVec3> = (0..8)
            .map(|i| {
                DVec3::new(
                    if i & 1 == 0 { lo.x } else { hi.x },
                    if i & 2 == 0 { lo.y } else { hi.y },
                    if i & 4 == 0 { lo.z } else { hi.z },
                )
            })
            .collect();
        // Each side as a quad (a, b, c, d) counter-clockwise seen from outside.
        let quads = [
            [0, 4, 6, 2], // −x
            [1, 3, 7, 5], // +x
            [0, 1, 5, 4], // −y
            [2, 6, 7, 3], // +y
            [0, 2, 3, 1], // −z
            [4, 5, 7, 6], // +z
        ];
        let faces = quads
            .iter()
            .flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]])
            .collect();
        (v, faces)
    }

    /// One frame of a free 0.2 m cloth patch in the plane x = 0 while a 4 cm slab in front of it
    /// (x ∈ [−5, −1] cm) moves +4 cm to x ∈ [−1, 3] cm: the patch starts 1 cm outside the
    /// slab's +x side and ends 1 cm inside it, nearer its −x side. Returns the patch's x after
    /// the frame.
    fn sweep(pairing: ContactPairing) -> Vec<f64> {
        let square = pinned_square(4, 0.2, 0.0);
        // (x, 0, z) → (0, x, z): the patch stands in the plane x = 0.
        let rest: Vec<DVec3> = square
            .rest
            .iter()
            .map(|p| DVec3::new(p.y, p.x, p.z))
            .collect();
        let model = ClothModel::new(
            rest.clone(),
            square.faces.clone(),
            &Material::default(),
            false,
        )
        .unwrap();
        // The outward normal of the body's face must be known: check the box's winding.
        let (start, faces) = boxed(DVec3::new(-0.05, -0.5, -0.5), DVec3::new(-0.01, 0.5, 0.5));
        let (end, _) = boxed(DVec3::new(-0.01, -0.5, -0.5), DVec3::new(0.03, 0.5, 0.5));
        let n = (start[3] - start[1]).cross(start[7] - start[1]).normalize();
        assert!(n.x > 0.99, "the box's +x side winds outward: {n}");
        let config = SolverConfig {
            substeps: 1,
            max_substeps: 1,
            gravity: 0.0,
            friction: 0.0,
            contact_pairing: pairing,
            ..SolverConfig::default()
        };
        let mut sim = ClothSimulator::new(model, config, Vec::new()).unwrap();
        sim.set_state(rest, vec![DVec3::ZERO; 25]).unwrap();
        let step = BodyStep {
            faces: &faces,
            start: &start,
            end: &end,
        };
        sim.step(Some(step), None).unwrap();
        sim.positions().iter().map(|p| p.x).collect()
    }

    #[test]
    fn carried_pairing_keeps_swept_cloth_on_the_side_it_started_on() {
        // HOOD's pairing (closest point on the end body) meets the swept patch inside the slab,
        // nearest its far side, and pushes it through: the scene does exercise the failure.
        let end = sweep(ContactPairing::End);
        assert!(end.iter().all(|&x| x < -0.005), "end pairing: {end:?}");
        // Carried from the start body, the patch stays in front of the slab's +x side (3 cm),
        // to within a few millimetres of the collision margin.
        let carried = sweep(ContactPairing::Carried);
        assert!(
            carried.iter().all(|&x| x > 0.025),
            "carried pairing: {carried:?}"
        );
    }

    #[test]
    fn the_pairing_is_a_validated_solver_key() {
        let t: pica::cloth::solver::SolverTable =
            toml::from_str("[solver]\ncontact_pairing = \"carried\"\n").unwrap();
        assert_eq!(t.solver.contact_pairing, ContactPairing::Carried);
        let e = toml::from_str::<pica::cloth::solver::SolverTable>(
            "[solver]\ncontact_pairing = \"nearest\"\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("contact_pairing") || e.contains("unknown variant"),
            "{e}"
        );
        assert_eq!(SolverConfig::default().contact_pairing, ContactPairing::End);
    }
}

mod files {
    use glam::DVec3;
    use pica::cloth::Material;
    use pica::cloth::scene::{capsule_mesh, pinned_square};
    use pica::cloth::sequence::{BodyMotion, ClothSequence, read_obj, write_obj};
    use pica::cloth::solver::SolverConfig;
    use pica::cloth::solver::contact::penetration_fraction;

    fn tmp(name: &str) -> std::path::PathBuf {
        let d =
            std::env::temp_dir().join(format!("pica-cloth-solver-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn sequence_npz_round_trips_and_rejects_bad_input() {
        let s = pinned_square(4, 0.3, 1.0);
        let frames: Vec<Vec<DVec3>> = (0..3)
            .map(|t| {
                s.rest
                    .iter()
                    .map(|p| *p + DVec3::Y * (t as f64 * 0.01))
                    .collect()
            })
            .collect();
        let (bp, bf) = capsule_mesh(0.1, 0.2, 8, 2, 2);
        let body = BodyMotion::new(bf, vec![bp.clone(); 3]).unwrap();
        let seq = ClothSequence {
            faces: s.faces.clone(),
            frames,
            material: Material::default(),
            fps: 30.0,
            body: Some(body),
            pinned: vec![0, 4],
        };
        let dir = tmp("seq");
        let path = dir.join("seq.npz");
        seq.save_npz(&path).unwrap();
        let back = ClothSequence::load_npz(&path).unwrap();
        assert_eq!(back.faces, seq.faces);
        assert_eq!(back.material, seq.material);
        assert_eq!(back.fps, 30.0);
        assert_eq!(back.pinned, vec![0, 4]);
        for (a, b) in back
            .frames
            .iter()
            .flatten()
            .zip(seq.frames.iter().flatten())
        {
            assert!((*a - *b).length() < 1e-6);
        }
        assert_eq!(
            back.body.as_ref().unwrap().faces,
            seq.body.as_ref().unwrap().faces
        );
        // The same file is a valid body motion (body_positions/body_faces).
        let motion = BodyMotion::load_npz(&path).unwrap();
        assert_eq!(motion.frame_count(), 3);
        assert_eq!(motion.frames[0].len(), bp.len());
        // OBJ per frame.
        let objs = seq.write_obj_frames(&dir.join("obj")).unwrap();
        assert_eq!(objs.len(), 6);
        let (p, f) = read_obj(&objs[2]).unwrap();
        assert_eq!(f, seq.faces);
        assert!((p[5] - seq.frames[1][5]).length() < 1e-6);
        // Bad input: missing array and out-of-range faces name the file and the array.
        let bad = dir.join("bad.npz");
        let mut out = pica::io::npz::NpzOut::create(&bad).unwrap();
        out.add("positions", &ndarray::Array3::<f32>::zeros((2, 3, 3)))
            .unwrap();
        out.add("faces", &ndarray::arr2(&[[0i64, 1, 7]])).unwrap();
        out.finish().unwrap();
        let e = ClothSequence::load_npz(&bad).unwrap_err().to_string();
        assert!(
            e.contains("bad.npz") && e.contains("faces") && e.contains("[0, 3)"),
            "{e}"
        );
        let e = BodyMotion::load_npz(&dir.join("missing.npz"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.npz"), "{e}");
        let mut out = pica::io::npz::NpzOut::create(&bad).unwrap();
        out.add("positions", &ndarray::Array2::<f32>::zeros((2, 3)))
            .unwrap();
        out.finish().unwrap();
        let e = BodyMotion::load_npz(&bad).unwrap_err().to_string();
        assert!(
            e.contains("positions") && e.contains("shape (*, *, 3)"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn obj_writer_and_reader_agree() {
        let dir = tmp("obj");
        let s = pinned_square(2, 1.0, 0.0);
        write_obj(&dir.join("a.obj"), &s.rest, &s.faces).unwrap();
        let (p, f) = read_obj(&dir.join("a.obj")).unwrap();
        assert_eq!(f, s.faces);
        assert_eq!(p.len(), s.rest.len());
        std::fs::write(dir.join("empty.obj"), "v 0 0 0\n").unwrap();
        let e = read_obj(&dir.join("empty.obj")).unwrap_err().to_string();
        assert!(e.contains("empty.obj"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn capsule_is_closed_outward_and_the_penetration_metric_sees_its_inside() {
        let (r, h) = (0.12, 0.25);
        let (p, f) = capsule_mesh(r, h, 48, 12, 8);
        // Signed volume (divergence theorem) is positive for outward winding and close to
        // the analytic π r² (2h) + 4/3 π r³.
        let vol: f64 = f
            .iter()
            .map(|t| p[t[0]].dot(p[t[1]].cross(p[t[2]])) / 6.0)
            .sum();
        let exact =
            std::f64::consts::PI * r * r * (2.0 * h) + 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        assert!((vol - exact).abs() < 0.02 * exact, "{vol} vs {exact}");
        // Every edge is shared by exactly two faces (closed, manifold).
        let mut edges = std::collections::HashMap::new();
        for t in &f {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        assert!(edges.values().all(|&c| c == 2));
        let inside = [
            DVec3::new(r - 0.01, 0.0, 0.0),
            DVec3::new(0.0, h + r - 0.005, 0.0),
        ];
        let outside = [
            DVec3::new(0.0, 0.1, r + 0.005),
            DVec3::new(0.0, -h - r - 0.01, 0.0),
        ];
        assert_eq!(penetration_fraction(&inside, &p, &f, 1e-3), 1.0);
        assert_eq!(penetration_fraction(&outside, &p, &f, 1e-3), 0.0);
        let both = [inside[0], outside[0], outside[1], inside[1]];
        assert_eq!(penetration_fraction(&both, &p, &f, 1e-3), 0.5);
    }

    #[test]
    fn solver_config_parses_and_names_bad_keys() {
        let path = std::path::Path::new("cloth.toml");
        let c: SolverConfig = pica::config::parse_config(
            path,
            "tolerance = 1e-7\nsubsteps = 2\nprojection = \"eigen\"\n",
            &[],
        )
        .unwrap();
        assert_eq!(c.tolerance, 1e-7);
        assert_eq!(c.substeps, 2);
        let e = pica::config::parse_config::<SolverConfig>(path, "tolerence = 1e-7\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("tolerence"), "{e}");
        let e = pica::config::parse_config::<SolverConfig>(path, "collision_margin = -1.0\n", &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("collision_margin") && e.contains("cloth.toml"),
            "{e}"
        );
    }
}

mod cli {
    use glam::DVec3;
    use pica::cloth::scene::{capsule_mesh, pinned_square};
    use pica::cloth::sequence::{BodyMotion, ClothSequence, write_obj};
    use std::process::Command;

    fn pica() -> Command {
        Command::new(env!("CARGO_BIN_EXE_pica"))
    }

    #[test]
    fn simulate_a_garment_obj_on_a_body_motion() {
        let dir =
            std::env::temp_dir().join(format!("pica-cloth-solver-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A small square 1 cm above a capsule's top; the capsule rises 1 cm per frame, so the
        // cloth must end up carried on top of it (not through it).
        let s = pinned_square(6, 0.2, 0.26);
        write_obj(&dir.join("garment.obj"), &s.rest, &s.faces).unwrap();
        let (bp, bf) = capsule_mesh(0.08, 0.1, 16, 4, 2);
        let frames: Vec<Vec<DVec3>> = (0..6)
            .map(|t| {
                bp.iter()
                    .map(|p| *p + DVec3::Y * (0.01 * t as f64))
                    .collect()
            })
            .collect();
        let motion = ClothSequence {
            faces: bf.clone(),
            frames: frames.clone(),
            material: Default::default(),
            fps: 30.0,
            body: None,
            pinned: vec![],
        };
        motion.save_npz(&dir.join("motion.npz")).unwrap();
        let out = dir.join("out");
        let status = pica()
            .args(["cloth", "simulate", "--garment"])
            .arg(dir.join("garment.obj"))
            .arg("--body-motion")
            .arg(dir.join("motion.npz"))
            .args(["--material", "0.2,23600,44400,4e-5", "--obj", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        let seq = ClothSequence::load_npz(&out.join("sequence.npz")).unwrap();
        assert_eq!(seq.frame_count(), 6);
        assert_eq!(seq.material.bending, 4e-5);
        assert!(out.join("report.json").exists() && out.join("config.resolved.toml").exists());
        assert!(out.join("obj/cloth_0005.obj").exists() && out.join("obj/body_0005.obj").exists());
        let body = BodyMotion::new(bf, frames).unwrap();
        let top = 0.1 + 0.08 + 0.05;
        let centre = seq.frames[5][s.rest.len() / 2];
        assert!(
            centre.y > top + 1e-3,
            "cloth centre {centre:?} below the body top {top}"
        );
        assert_eq!(
            seq.body.unwrap().frames,
            body.frames
                .iter()
                .map(|f| f.iter().map(|p| p.as_vec3().as_dvec3()).collect::<Vec<_>>())
                .collect::<Vec<_>>()
        );

        // Bad arguments: clear messages, non-zero exit.
        let bad = pica()
            .args([
                "cloth",
                "simulate",
                "--scene",
                "square",
                "--material",
                "1,2,3",
            ])
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!bad.status.success());
        let msg = String::from_utf8_lossy(&bad.stderr);
        assert!(
            msg.contains("--material") && msg.contains("four numbers"),
            "{msg}"
        );
        let bad = pica()
            .args(["cloth", "simulate", "--garment"])
            .arg(dir.join("garment.obj"))
            .args(["--pin", "999", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let msg = String::from_utf8_lossy(&bad.stderr);
        assert!(!bad.status.success() && msg.contains("--pin 999"), "{msg}");
        std::fs::remove_dir_all(&dir).ok();
    }
}

mod cc0 {
    use pica::cloth::Material;
    use pica::cloth::sequence::{BodyMotion, read_obj};
    use pica::cloth::solver::contact::penetration_fraction;
    use pica::cloth::solver::{BodyStep, ClothModel, ClothSimulator, SolverConfig};
    use std::path::Path;

    #[test]
    fn makehuman_skirt_drapes_on_the_makehuman_body() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let (rest, faces) = read_obj(&root.join("assets/garments/skirt-low.obj")).unwrap();
        let body = BodyMotion::load_npz(&root.join("assets/body/makehuman-test.npz")).unwrap();
        let y = &body.frames[0];
        let top = rest.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        let pinned: Vec<usize> = (0..rest.len())
            .filter(|&v| rest[v].y >= top - 0.01)
            .collect();
        let before = penetration_fraction(&rest, y, &body.faces, 1e-3);
        let model = ClothModel::new(rest.clone(), faces, &Material::default(), false).unwrap();
        let config = SolverConfig::default();
        let tol = config.tolerance;
        let mut sim = ClothSimulator::new(model, config, pinned.clone()).unwrap();
        let mut worst: f64 = 0.0;
        for f in 0..30 {
            let step = BodyStep {
                faces: &body.faces,
                start: y,
                end: y,
            };
            let r = sim.step(Some(step), None).unwrap();
            assert!(r.converged && r.gradient_norm <= tol, "frame {f}: {r:?}");
            worst = worst.max(penetration_fraction(sim.positions(), y, &body.faces, 1e-3));
        }
        let drop = rest
            .iter()
            .zip(sim.positions())
            .map(|(a, b)| a.y - b.y)
            .fold(0.0, f64::max);
        println!(
            "pinned {} before {before} worst {worst} max drop {drop}",
            pinned.len()
        );
        assert!(
            worst < 0.01,
            "penetration fraction {worst} (rest mesh: {before})"
        );
    }
}

mod robustness {
    use glam::DVec3;
    use pica::cloth::Material;
    use pica::cloth::scene;
    use pica::cloth::solver::{BodyStep, ClothModel, ClothSimulator, SolverConfig};

    fn square_sim(config: SolverConfig) -> (scene::Scene, ClothSimulator) {
        let s = scene::pinned_square(6, 0.3, 1.0);
        let m =
            ClothModel::new(s.rest.clone(), s.faces.clone(), &Material::default(), false).unwrap();
        let sim = ClothSimulator::new(m, config, s.pinned.clone()).unwrap();
        (s, sim)
    }

    #[test]
    fn frames_that_do_not_converge_are_redone_with_substeps() {
        // Two Newton iterations cannot reach 1e-9 N from a flat start in one 1/30 s step.
        let config = SolverConfig {
            max_newton_iterations: 2,
            tolerance: 1e-9,
            max_substeps: 64,
            ..SolverConfig::default()
        };
        let (_, mut sim) = square_sim(config);
        let r = sim.step(None, None).unwrap();
        assert!(r.substeps > 1, "{r:?}");
        assert_eq!(r.newton_iterations.len(), r.substeps);
        // With too few allowed substeps the frame is reported as not converged, not hidden.
        let config = SolverConfig {
            max_newton_iterations: 1,
            tolerance: 1e-12,
            max_substeps: 1,
            ..SolverConfig::default()
        };
        let (_, mut sim) = square_sim(config);
        let r = sim.step(None, None).unwrap();
        assert!(!r.converged && r.gradient_norm > 1e-12);
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        let s = scene::pinned_square(4, 0.3, 1.0);
        let m =
            ClothModel::new(s.rest.clone(), s.faces.clone(), &Material::default(), false).unwrap();
        let e = ClothSimulator::new(m.clone(), SolverConfig::default(), vec![999]).unwrap_err();
        assert!(e.to_string().contains("999"), "{e}");
        let bad = SolverConfig {
            fps: 0.0,
            ..SolverConfig::default()
        };
        let e = ClothSimulator::new(m, bad, vec![]).unwrap_err();
        assert!(e.to_string().contains("fps"), "{e}");
        let (s, mut sim) = square_sim(SolverConfig::default());
        let e = sim.step(None, Some(&[DVec3::ZERO])).unwrap_err();
        assert!(e.to_string().contains("pin targets"), "{e}");
        let body = vec![DVec3::ZERO, DVec3::X, DVec3::Z];
        let step = BodyStep {
            faces: &[[0, 1, 5]],
            start: &body,
            end: &body,
        };
        let e = sim.step(Some(step), None).unwrap_err();
        assert!(e.to_string().contains("face 0"), "{e}");
        let nan = vec![DVec3::ZERO, DVec3::X, DVec3::splat(f64::NAN)];
        let step = BodyStep {
            faces: &[[0, 1, 2]],
            start: &body,
            end: &nan,
        };
        let e = sim.step(Some(step), None).unwrap_err();
        assert!(e.to_string().contains("not finite"), "{e}");
        // Degenerate rest faces and unused vertices are refused.
        let mut rest = s.rest.clone();
        rest[1] = rest[0];
        let e = ClothModel::new(rest, s.faces.clone(), &Material::default(), false).unwrap_err();
        assert!(e.to_string().contains("degenerate"), "{e}");
        let mut rest = s.rest.clone();
        rest.push(DVec3::ONE);
        let e = ClothModel::new(rest, s.faces.clone(), &Material::default(), false).unwrap_err();
        assert!(e.to_string().contains("no face"), "{e}");
    }
}

mod against_eval {
    //! The solver's frames against `pica::cloth::eval` (HOOD's metric protocol, an independent
    //! implementation of the same potential on Burn tensors): every solved frame is a stationary
    //! point of the potential that the evaluator builds from the two frames before it.
    use glam::DVec3;
    use pica::cloth::Material;
    use pica::cloth::eval::{EvalConfig, EvalSequence, evaluate};
    use pica::cloth::scene::pinned_square;
    use pica::cloth::sequence::ClothSequence;
    use pica::cloth::solver::{ClothModel, ClothSimulator, SolverConfig};

    #[test]
    fn solved_frames_have_a_vanishing_hood_gradient_norm() {
        // No pins, no body: a spinning, expanding square in free fall (stretch, bending, inertia
        // and gravity all act; pinned vertices would carry constraint forces).
        let s = pinned_square(8, 0.3, 1.0);
        let model =
            ClothModel::new(s.rest.clone(), s.faces.clone(), &Material::default(), false).unwrap();
        let config = SolverConfig {
            tolerance: 1e-9,
            ..SolverConfig::default()
        };
        let mut sim = ClothSimulator::new(model, config, vec![]).unwrap();
        let v: Vec<DVec3> = s
            .rest
            .iter()
            .map(|p| {
                let r = *p - DVec3::new(0.0, 1.0, 0.0);
                DVec3::new(-r.z, 0.3 * r.x * r.z, r.x) * 0.05 + r * 0.01
            })
            .collect();
        sim.set_state(s.rest.clone(), v).unwrap();
        let mut frames = vec![sim.positions().to_vec()];
        for _ in 0..6 {
            let r = sim.step(None, None).unwrap();
            assert!(r.converged);
            frames.push(sim.positions().to_vec());
        }
        let dir = std::env::temp_dir().join(format!("pica-cloth-vs-eval-{}", std::process::id()));
        let path = dir.join("seq.npz");
        let mut seq = ClothSequence {
            faces: s.faces.clone(),
            frames,
            material: Material::default(),
            fps: 30.0,
            body: None,
            pinned: vec![],
        };
        seq.save_npz(&path).unwrap();
        let report = evaluate(
            &EvalSequence::load_npz(&path).unwrap(),
            &EvalConfig::default(),
            |_| {},
        )
        .unwrap();
        // Frame 1 starts from the given velocity, not x1 − x0, so the evaluator sees frames ≥ 2.
        let weight = 0.2 * 0.09 * 9.81 / s.rest.len() as f64;
        let worst = report
            .frames
            .iter()
            .map(|f| f.grad_norm)
            .fold(0.0, f64::max);
        println!("evaluator |∇E| at solved frames ≤ {worst:e} N (mean vertex weight {weight:e} N)");
        for f in &report.frames {
            assert!(
                f.grad_norm < 1e-3 * weight,
                "evaluator's |∇E| {} at a solved frame",
                f.grad_norm
            );
        }
        // The check can fail: nudge the last frame by 0.1 mm and the gradient norm grows.
        let last = seq.frames.len() - 1;
        for (i, p) in seq.frames[last].iter_mut().enumerate() {
            p.y += 1e-4 * ((i % 3) as f64 - 1.0);
        }
        seq.save_npz(&path).unwrap();
        let nudged = evaluate(
            &EvalSequence::load_npz(&path).unwrap(),
            &EvalConfig::default(),
            |_| {},
        )
        .unwrap();
        let g = nudged.frames.last().unwrap().grad_norm;
        assert!(g > 1e-2 * weight, "nudged frame |∇E| {g}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn pinned_vertices_are_left_out_of_the_gradient_norm() {
        // A square sagging from its four pinned corners: the pins carry the cloth's weight as
        // constraint forces, the free vertices are at a stationary point of the potential.
        let s = pinned_square(8, 0.3, 1.0);
        let model =
            ClothModel::new(s.rest.clone(), s.faces.clone(), &Material::default(), false).unwrap();
        let config = SolverConfig {
            tolerance: 1e-9,
            ..SolverConfig::default()
        };
        let mut sim = ClothSimulator::new(model, config, s.pinned.clone()).unwrap();
        let mut frames = vec![sim.positions().to_vec()];
        for _ in 0..5 {
            assert!(sim.step(None, None).unwrap().converged);
            frames.push(sim.positions().to_vec());
        }
        let dir = std::env::temp_dir().join(format!("pica-cloth-pins-eval-{}", std::process::id()));
        let path = dir.join("seq.npz");
        let seq = ClothSequence {
            faces: s.faces.clone(),
            frames,
            material: Material::default(),
            fps: 30.0,
            body: None,
            pinned: s.pinned.clone(),
        };
        seq.save_npz(&path).unwrap();
        let loaded = EvalSequence::load_npz(&path).unwrap();
        let mut pins: Vec<u32> = s.pinned.iter().map(|&p| p as u32).collect();
        pins.sort_unstable();
        let mut got = loaded.pinned.clone();
        got.sort_unstable();
        assert_eq!(got, pins);
        let weight = 0.2 * 0.09 * 9.81 / s.rest.len() as f64;
        let with_pins = evaluate(&loaded, &EvalConfig::default(), |_| {}).unwrap();
        for f in &with_pins.frames {
            assert!(
                f.grad_norm < 1e-3 * weight,
                "free-vertex |∇E| {}",
                f.grad_norm
            );
        }
        // Counting the pins (the old behaviour) makes the norm large: the check can fail.
        let mut unpinned = loaded.clone();
        unpinned.pinned.clear();
        let all = evaluate(&unpinned, &EvalConfig::default(), |_| {}).unwrap();
        assert!(all.frames.last().unwrap().grad_norm > 1e-1 * weight);
        std::fs::remove_dir_all(&dir).ok();
    }
}
