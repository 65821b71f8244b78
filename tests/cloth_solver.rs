//! The implicit cloth solver: element gradients and Hessians against finite differences, the
//! SPD projection, the linear solver, and the built-in scenes (settling, draping, convergence).

use glam::DVec3;
use pica::cloth::Material;
use pica::cloth::solver::contact::{Contact, FrictionAnchor, Penalty};
use pica::cloth::solver::linalg::{BlockSparse, pcg, project_psd, symmetric_eigen};
use pica::cloth::solver::stvk::Projection;
use pica::cloth::solver::{ClothModel, SolverConfig, StepProblem};
use pica::cloth::solver::{bending, closest, stvk, topology};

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
    let hs = topology::hinges(&faces);
    assert_eq!(hs.len(), 1);
    assert_eq!(hs[0].vertices, [0, 1, 2, 3]);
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
fn closest_point_on_triangle_and_bvh_agree_with_brute_force() {
    let mut noise = Noise(5);
    let positions: Vec<DVec3> = (0..60).map(|_| noise.vec(1.0)).collect();
    let faces: Vec<[usize; 3]> = (0..40).map(|i| [i, i + 7, i + 13]).collect();
    let bvh = closest::TriangleBvh::new(&positions, &faces);
    for _ in 0..200 {
        let p = noise.vec(1.5);
        let mut best = f64::INFINITY;
        for f in &faces {
            let (q, b) = closest::closest_point_on_triangle(
                p,
                positions[f[0]],
                positions[f[1]],
                positions[f[2]],
            );
            let recon = positions[f[0]] * b[0] + positions[f[1]] * b[1] + positions[f[2]] * b[2];
            assert!((recon - q).length() < 1e-12);
            assert!(b.iter().all(|&w| w >= -1e-12) && (b.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            // No sampled point of the triangle is closer.
            for (u, v) in [(0.2, 0.3), (0.6, 0.1), (0.0, 0.5), (1.0 / 3.0, 1.0 / 3.0)] {
                let s = positions[f[0]] * (1.0 - u - v) + positions[f[1]] * u + positions[f[2]] * v;
                assert!((s - p).length() >= (q - p).length() - 1e-12);
            }
            best = best.min((q - p).length());
        }
        let hit = bvh.closest(p, 10.0).unwrap();
        assert!(
            (hit.distance - best).abs() < 1e-12,
            "bvh {} vs brute {best}",
            hit.distance
        );
        assert!(bvh.closest(p, best * 0.99).is_none());
    }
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
    use glam::DVec3;
    use pica::cloth::Material;
    use pica::cloth::scene::{self, Scene};
    use pica::cloth::solver::{BodyStep, ClothModel, ClothSimulator, FrameReport, SolverConfig};

    /// Runs `scene` for `frames` frames, returning each frame's report and mechanical energy.
    pub fn run(
        scene: &Scene,
        config: SolverConfig,
        frames: usize,
    ) -> (ClothSimulator, Vec<(FrameReport, f64)>) {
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
            out.push((r, e));
        }
        (sim, out)
    }

    #[test]
    fn scratch_square() {
        let s = scene::pinned_square(16, 0.5, 1.0);
        let t = std::time::Instant::now();
        let (_sim, rep) = run(&s, SolverConfig::default(), 60);
        for (r, e) in &rep {
            println!(
                "{:?} cg {} g {:.3e} conv {} E {:.6e} sub {}",
                r.newton_iterations, r.cg_iterations, r.gradient_norm, r.converged, e, r.substeps
            );
        }
        println!("{:?}", t.elapsed());
    }

    #[test]
    fn scratch_skirt() {
        let s = scene::skirt_on_capsule(60, 30.0, Default::default());
        let t = std::time::Instant::now();
        let mut c = SolverConfig::default();
        if let Ok(v) = std::env::var("FRIC") {
            c.friction = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("SLIP") {
            c.friction_slip = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("W") {
            c.collision_weight = v.parse().unwrap();
        }
        let (_sim, rep) = run(&s, c, 60);
        for (r, e) in &rep {
            println!(
                "{:?} cg {} ls {} t {:.3} g {:.3e} conv {} E {:.6e} sub {} contacts {}",
                r.newton_iterations,
                r.cg_iterations,
                r.line_search_evaluations,
                r.seconds,
                r.gradient_norm,
                r.converged,
                e,
                r.substeps,
                r.contacts
            );
        }
        println!("{:?}", t.elapsed());
    }
}
