//! Geometry core: normals, topology, closest point, kd-tree, OBJ io, frames, Laplacians,
//! barycentric sampling and BFS-parity coarsening, checked against closed forms, brute force and
//! invariants.

use glam::Vec3;
use pica::geometry::*;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::path::Path;

// ---------------------------------------------------------------- shapes

/// A planar `nx × ny`-vertex grid in the z = 0 plane with spacing `h`, two CCW triangles per cell.
fn grid(nx: usize, ny: usize, h: f32) -> Mesh {
    let mut pos = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            pos.push(Vec3::new(i as f32 * h, j as f32 * h, 0.0));
        }
    }
    let mut faces = Vec::new();
    let id = |i: usize, j: usize| (j * nx + i) as u32;
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh::new(pos, faces).unwrap()
}

/// A closed latitude–longitude sphere of radius `r` with outward CCW faces.
fn uv_sphere(n_lat: usize, n_lon: usize, r: f32) -> Mesh {
    let mut pos = vec![Vec3::new(0.0, r, 0.0)];
    for i in 1..n_lat {
        let th = std::f32::consts::PI * i as f32 / n_lat as f32;
        for j in 0..n_lon {
            let ph = 2.0 * std::f32::consts::PI * j as f32 / n_lon as f32;
            pos.push(r * Vec3::new(th.sin() * ph.cos(), th.cos(), -th.sin() * ph.sin()));
        }
    }
    pos.push(Vec3::new(0.0, -r, 0.0));
    let south = (pos.len() - 1) as u32;
    let ring = |i: usize, j: usize| (1 + (i - 1) * n_lon + j % n_lon) as u32;
    let mut faces = Vec::new();
    for j in 0..n_lon {
        faces.push([0, ring(1, j), ring(1, j + 1)]);
    }
    for i in 1..n_lat - 1 {
        for j in 0..n_lon {
            faces.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
            faces.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
        }
    }
    for j in 0..n_lon {
        faces.push([south, ring(n_lat - 1, j + 1), ring(n_lat - 1, j)]);
    }
    Mesh::new(pos, faces).unwrap()
}

fn random_mesh(rng: &mut StdRng, n_faces: usize) -> Mesh {
    // A jittered grid folded into 3D plus a cloud of loose triangles.
    let g = grid(12, 12, 0.1);
    let mut pos: Vec<Vec3> = g
        .positions
        .iter()
        .map(|p| {
            Vec3::new(
                p.x,
                p.y,
                0.3 * (p.x * 7.0).sin() * (p.y * 5.0).cos() + 0.01 * rng.random::<f32>(),
            )
        })
        .collect();
    let mut faces = g.faces.clone();
    while faces.len() < n_faces {
        let c = Vec3::new(rng.random(), rng.random(), rng.random()) * 2.0 - 1.0;
        let base = pos.len() as u32;
        for _ in 0..3 {
            pos.push(c + 0.2 * (Vec3::new(rng.random(), rng.random(), rng.random()) - 0.5));
        }
        faces.push([base, base + 1, base + 2]);
    }
    Mesh::new(pos, faces).unwrap()
}

// ---------------------------------------------------------------- normals and areas

#[test]
fn face_normals_and_areas_match_closed_forms() {
    let m = Mesh::new(
        vec![
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 3.0, 0.0),
        ],
        vec![[0, 1, 2], [0, 2, 1]],
    )
    .unwrap();
    let n = face_normals(&m);
    assert!((n[0] - Vec3::Z).length() < 1e-6);
    assert!((n[1] + Vec3::Z).length() < 1e-6);
    let a = face_areas(&m);
    assert!((a[0] - 3.0).abs() < 1e-6 && (a[1] - 3.0).abs() < 1e-6);
}

#[test]
fn sphere_vertex_normals_are_radial_and_area_converges() {
    let r = 1.7;
    let m = uv_sphere(48, 96, r);
    let n = vertex_normals(&m);
    for (p, n) in m.positions.iter().zip(&n) {
        assert!(n.dot(*p / r) > 0.999, "normal {n} at {p}");
    }
    let area = surface_area(&m);
    let exact = 4.0 * std::f32::consts::PI * r * r;
    assert!(
        (area - exact).abs() / exact < 2e-3,
        "area {area} vs {exact}"
    );
}

#[test]
fn vertex_normals_weight_faces_by_area() {
    // Vertex 0 touches a big face in the z = 0 plane and a small face in the x = 0 plane.
    let m = Mesh::new(
        vec![
            Vec3::ZERO,
            Vec3::new(4.0, 0.0, 0.0),
            Vec3::new(0.0, 4.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
    .unwrap();
    // Big face normal +z (area 8), small face normal +x·… : (0,4,0)×(0,0,1) = (4,0,0), area 2.
    let expected = (Vec3::new(0.0, 0.0, 16.0) + Vec3::new(4.0, 0.0, 0.0)).normalize();
    let n = vertex_normals(&m);
    assert!((n[0] - expected).length() < 1e-6, "{} vs {expected}", n[0]);
}

// ---------------------------------------------------------------- topology

#[test]
fn closed_sphere_satisfies_euler_and_every_edge_is_a_hinge() {
    let m = uv_sphere(6, 10, 1.0);
    let e = unique_edges(&m);
    let v = m.vertex_count() as i64;
    let f = m.face_count() as i64;
    assert_eq!(v - e.len() as i64 + f, 2);
    assert_eq!(2 * e.len(), 3 * m.face_count());
    assert!(e.windows(2).all(|w| w[0] < w[1]) && e.iter().all(|[a, b]| a < b));
    let h = hinges(&m);
    assert_eq!(h.len(), e.len());
    assert!(boundary_edges(&m).is_empty() && boundary_loops(&m).is_empty());
    for hg in &h {
        for k in 0..2 {
            let face = m.faces[hg.faces[k] as usize];
            assert!(face.contains(&hg.edge[0]) && face.contains(&hg.edge[1]));
            assert!(face.contains(&hg.opposite[k]) && !hg.edge.contains(&hg.opposite[k]));
        }
        assert_ne!(hg.faces[0], hg.faces[1]);
    }
}

#[test]
fn quad_has_one_hinge_with_its_opposite_vertices() {
    let m = Mesh::new(
        vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
        vec![[0, 1, 2], [0, 2, 3]],
    )
    .unwrap();
    assert_eq!(
        hinges(&m),
        vec![Hinge {
            edge: [0, 2],
            faces: [0, 1],
            opposite: [1, 3]
        }]
    );
    assert_eq!(
        unique_edges(&m),
        vec![[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]
    );
    assert_eq!(boundary_loops(&m), vec![vec![0, 1, 2, 3]]);
    let fa = face_adjacency(&m);
    assert_eq!(fa.row(0), &[1]);
    assert_eq!(fa.row(1), &[0]);
}

#[test]
fn non_manifold_edge_keeps_first_two_faces() {
    // Three fins on edge (0, 1).
    let m = Mesh::new(
        vec![
            Vec3::ZERO,
            Vec3::X,
            Vec3::Y,
            Vec3::Z,
            Vec3::new(0.0, -1.0, 0.0),
        ],
        vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
    )
    .unwrap();
    let h = hinges(&m);
    assert_eq!(h.len(), 1);
    assert_eq!(h[0].faces, [0, 1]);
    assert_eq!(h[0].opposite, [2, 3]);
    let fa = face_adjacency(&m);
    assert_eq!(fa.row(2), &[0, 1]);
}

#[test]
fn grid_adjacency_and_boundary() {
    let (nx, ny) = (5, 4);
    let m = grid(nx, ny, 1.0);
    let vv = vertex_vertex_adjacency(&m);
    // Interior vertices of this triangulation have 6 neighbours, corners 2 or 3.
    assert_eq!(vv.degree(nx + 1), 6);
    assert_eq!(vv.degree(0), 3);
    assert_eq!(vv.degree(nx - 1), 2);
    for v in 0..m.vertex_count() {
        for &w in vv.row(v) {
            assert!(vv.row(w as usize).contains(&(v as u32)), "symmetric");
        }
    }
    let vf = vertex_face_adjacency(&m);
    let total: usize = (0..m.vertex_count()).map(|v| vf.degree(v)).sum();
    assert_eq!(total, 3 * m.face_count());
    for v in 0..m.vertex_count() {
        for &f in vf.row(v) {
            assert!(m.faces[f as usize].contains(&(v as u32)));
        }
    }
    let loops = boundary_loops(&m);
    assert_eq!(loops.len(), 1);
    assert_eq!(loops[0].len(), 2 * (nx - 1) + 2 * (ny - 1));
    // The loop follows the CCW face orientation: 0 → 1 → … along the bottom row.
    assert_eq!(&loops[0][..3], &[0, 1, 2]);
    assert_eq!(boundary_edges(&m).len(), loops[0].len());
    let h = hinges(&m);
    assert_eq!(h.len(), unique_edges(&m).len() - loops[0].len());
}

#[test]
fn annulus_has_two_boundary_loops_and_components_are_found() {
    // A 4×4 grid with the centre cell removed, plus a separate triangle.
    let g = grid(4, 4, 1.0);
    let centre = [5u32, 6, 10, 9];
    let mut faces: Vec<[u32; 3]> = g
        .faces
        .iter()
        .copied()
        .filter(|f| !f.iter().all(|v| centre.contains(v)))
        .collect();
    let mut pos = g.positions.clone();
    pos.extend([
        Vec3::new(9.0, 0.0, 0.0),
        Vec3::new(10.0, 0.0, 0.0),
        Vec3::new(9.0, 1.0, 0.0),
    ]);
    faces.push([16, 17, 18]);
    let m = Mesh::new(pos, faces).unwrap();
    let loops = boundary_loops(&m);
    assert_eq!(loops.len(), 3);
    let lens: Vec<usize> = loops.iter().map(Vec::len).collect();
    assert_eq!(lens, vec![12, 4, 3]);
    // The hole loop runs opposite to the outer loop (clockwise seen from +z).
    let hole = &loops[1];
    let signed: f32 = (0..4)
        .map(|i| {
            let a = m.positions[hole[i] as usize];
            let b = m.positions[hole[(i + 1) % 4] as usize];
            a.x * b.y - b.x * a.y
        })
        .sum();
    assert!(signed < 0.0);
    let (comp, n) = connected_components(&vertex_vertex_adjacency(&m));
    assert_eq!(n, 2);
    assert!(comp[..16].iter().all(|&c| c == 0) && comp[16..].iter().all(|&c| c == 1));
}

// ---------------------------------------------------------------- closest point

#[test]
fn closest_point_on_triangle_regions() {
    let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
    let cases = [
        (Vec3::new(0.25, 0.25, 2.0), Vec3::new(0.25, 0.25, 0.0)), // face
        (Vec3::new(-1.0, -1.0, 0.5), a),                          // vertex a
        (Vec3::new(3.0, -0.5, 0.0), b),                           // vertex b
        (Vec3::new(-0.2, 4.0, 0.0), c),                           // vertex c
        (Vec3::new(0.5, -1.0, 0.0), Vec3::new(0.5, 0.0, 0.0)),    // edge ab
        (Vec3::new(-1.0, 0.5, 1.0), Vec3::new(0.0, 0.5, 0.0)),    // edge ca
        (Vec3::new(1.0, 1.0, 0.0), Vec3::new(0.5, 0.5, 0.0)),     // edge bc
    ];
    for (p, want) in cases {
        let (q, bary) = closest_point_on_triangle(p, a, b, c);
        assert!((q - want).length() < 1e-6, "{p}: {q} vs {want}");
        let rebuilt = bary[0] * a + bary[1] * b + bary[2] * c;
        assert!((rebuilt - q).length() < 1e-6);
        assert!(bary.iter().all(|&w| w >= -1e-6) && (bary.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }
    // A degenerate (collinear) triangle still gives the closest point on its segment.
    let (q, _) = closest_point_on_triangle(Vec3::new(0.5, 1.0, 0.0), a, b, 2.0 * b);
    assert!((q - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-6);
}

#[test]
fn bvh_matches_brute_force_on_random_meshes() {
    let mut rng = StdRng::seed_from_u64(7);
    for n_faces in [1, 5, 300, 2000] {
        let m = if n_faces < 242 {
            // Small meshes: loose random triangles only.
            let pos: Vec<Vec3> = (0..3 * n_faces)
                .map(|_| Vec3::new(rng.random(), rng.random(), rng.random()))
                .collect();
            let faces = (0..n_faces as u32)
                .map(|f| [3 * f, 3 * f + 1, 3 * f + 2])
                .collect();
            Mesh::new(pos, faces).unwrap()
        } else {
            // Add zero-area faces (a collinear one and a point) to exercise the fallback.
            let m = random_mesh(&mut rng, n_faces);
            let mut pos = m.positions.clone();
            let mut faces = m.faces.clone();
            let b = pos.len() as u32;
            pos.extend([
                Vec3::new(0.2, 1.4, 0.1),
                Vec3::new(0.4, 1.4, 0.1),
                Vec3::new(0.9, 1.4, 0.1),
            ]);
            pos.extend([Vec3::new(-1.3, 0.2, 0.5); 3]);
            faces.extend([[b, b + 1, b + 2], [b + 3, b + 4, b + 5]]);
            Mesh::new(pos, faces).unwrap()
        };
        let bvh = TriangleBvh::new(&m).unwrap();
        let queries: Vec<Vec3> = (0..400)
            .map(|_| Vec3::new(rng.random(), rng.random(), rng.random()) * 3.0 - 1.5)
            .collect();
        let got = bvh.closest_points(&queries).unwrap();
        for (q, g) in queries.iter().zip(&got) {
            let want = closest_point_brute_force(&m, *q).unwrap();
            assert!(
                (g.distance - want.distance).abs() < 1e-5,
                "{q}: {g:?} vs {want:?}"
            );
            let [a, b, c] = m.triangle(g.face as usize);
            let rebuilt = g.bary[0] * a + g.bary[1] * b + g.bary[2] * c;
            assert!((rebuilt - g.point).length() < 1e-5);
            assert!((g.point.distance(*q) - g.distance).abs() < 1e-5);
        }
        // Within-radius queries agree with the unbounded answer.
        for (q, g) in queries.iter().zip(&got) {
            let r = bvh.closest_point_within(*q, 0.2);
            assert_eq!(r.is_some(), g.distance <= 0.2, "{q}");
            if let Some(r) = r {
                assert!((r.distance - g.distance).abs() < 1e-6);
            }
        }
    }
}

#[test]
fn bvh_refit_tracks_moved_vertices() {
    let mut rng = StdRng::seed_from_u64(3);
    let m = uv_sphere(12, 24, 1.0);
    let mut bvh = TriangleBvh::new(&m).unwrap();
    let moved: Vec<Vec3> = m
        .positions
        .iter()
        .map(|p| *p * Vec3::new(1.5, 0.7, 1.0) + Vec3::new(0.3, 0.0, -0.2))
        .collect();
    bvh.refit(&moved).unwrap();
    let m2 = m.with_positions(moved).unwrap();
    for _ in 0..300 {
        let q = Vec3::new(rng.random(), rng.random(), rng.random()) * 4.0 - 2.0;
        let want = closest_point_brute_force(&m2, q).unwrap();
        assert!((bvh.closest_point(q).unwrap().distance - want.distance).abs() < 1e-5);
    }
    assert!(bvh.refit(&m2.positions[1..]).is_err());
    // Non-finite queries are refused, never answered with a made-up point.
    assert!(bvh.closest_point(Vec3::NAN).is_none());
    assert!(bvh.closest_point_within(Vec3::INFINITY, 1.0).is_none());
    let e = bvh
        .closest_points(&[Vec3::ZERO, Vec3::new(0.0, f32::NAN, 0.0)])
        .unwrap_err()
        .to_string();
    assert!(e.contains("query 1"), "{e}");
    assert!(bvh.closest_points_within(&[Vec3::NAN], 1.0).is_err());
    assert!(TriangleBvh::new(&Mesh::new(vec![Vec3::ZERO], vec![]).unwrap()).is_err());
}

// ---------------------------------------------------------------- kd-tree

#[test]
fn kd_tree_matches_brute_force() {
    let mut rng = StdRng::seed_from_u64(11);
    let pts: Vec<Vec3> = (0..3000)
        .map(|_| Vec3::new(rng.random(), rng.random(), rng.random()))
        .collect();
    let tree = PointTree::new(&pts).unwrap();
    assert_eq!(tree.len(), pts.len());
    let queries: Vec<Vec3> = (0..200)
        .map(|_| Vec3::new(rng.random(), rng.random(), rng.random()) * 1.2 - 0.1)
        .collect();
    let batch = tree.nearest_batch(&queries).unwrap();
    for (q, got) in queries.iter().zip(&batch) {
        let mut d: Vec<(f32, u32)> = pts
            .iter()
            .enumerate()
            .map(|(i, p)| (p.distance(*q), i as u32))
            .collect();
        d.sort_by(|a, b| a.0.total_cmp(&b.0));
        assert!((got.distance - d[0].0).abs() < 1e-6);
        assert_eq!(Some(*got), tree.nearest(*q));
        let k = tree.nearest_k(*q, 5);
        assert_eq!(k.len(), 5);
        for (n, want) in k.iter().zip(&d) {
            assert!((n.distance - want.0).abs() < 1e-6);
        }
        let r = 0.08;
        let mut within: Vec<u32> = tree.within(*q, r).iter().map(|n| n.index).collect();
        within.sort_unstable();
        let mut want: Vec<u32> = d.iter().filter(|x| x.0 <= r).map(|x| x.1).collect();
        want.sort_unstable();
        assert_eq!(within, want);
    }
    assert!(tree.nearest(Vec3::NAN).is_none());
    assert!(tree.nearest_k(Vec3::NAN, 3).is_empty() && tree.within(Vec3::NAN, 1.0).is_empty());
    assert!(
        tree.nearest_batch(&[Vec3::ZERO, Vec3::NAN])
            .unwrap_err()
            .to_string()
            .contains("query 1")
    );
    assert!(PointTree::new(&[]).is_err());
    assert!(PointTree::new(&[Vec3::NAN]).is_err());
}

// ---------------------------------------------------------------- OBJ

const SAMPLE_OBJ: &str = "\
# a quad, a pentagon and a triangle in two groups, with UVs
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
v 2 1 0.5
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vt 0.5 0.5
g front
f 1/1 2/2 3/3 4/4
g side
f 2/2 5/5 6/3 3/3 -3/5
g front
f 1/1 3/3 4/4
";

#[test]
fn obj_reads_quads_ngons_groups_and_uvs() {
    let o = parse_obj(SAMPLE_OBJ, Path::new("sample.obj")).unwrap();
    assert_eq!(o.mesh.vertex_count(), 6);
    assert_eq!(o.mesh.face_count(), 2 + 3 + 1);
    assert_eq!(o.mesh.faces[0], [0, 1, 2]);
    assert_eq!(o.mesh.faces[1], [0, 2, 3]);
    assert_eq!(o.mesh.faces[4], [1, 2, 3]); // fan of the pentagon, relative index -3 = vertex 4
    assert_eq!(o.groups, vec!["front".to_string(), "side".to_string()]);
    assert_eq!(o.face_groups, vec![0, 0, 1, 1, 1, 0]);
    assert_eq!(o.faces_in_group("front"), vec![0, 1, 5]);
    let uv = o.uvs.as_ref().unwrap();
    assert_eq!(uv.faces[2], [1, 4, 2]);
    let (side, kept) = o.group_mesh("side").unwrap();
    assert_eq!(kept, vec![1, 2, 3, 4, 5]);
    assert_eq!(side.face_count(), 3);
}

#[test]
fn obj_round_trip_is_exact_and_agrees_with_tobj() {
    let o = parse_obj(SAMPLE_OBJ, Path::new("sample.obj")).unwrap();
    let dir = std::env::temp_dir().join(format!("pica-geometry-{}", std::process::id()));
    let path = dir.join("round.obj");
    write_obj(&path, &o).unwrap();
    let back = read_obj(&path).unwrap();
    assert_eq!(back, o);

    // Irrational coordinates survive bit-exactly.
    let m = uv_sphere(5, 7, 0.123_456_79);
    write_mesh_obj(&path, &m).unwrap();
    assert_eq!(read_obj(&path).unwrap().mesh, m);

    // tobj (independent parser) sees the same triangles, as position triples, per group.
    let (models, _) = tobj::load_obj_buf(
        &mut SAMPLE_OBJ.as_bytes(),
        &tobj::LoadOptions {
            triangulate: true,
            single_index: false,
            ..Default::default()
        },
        |_| Ok(Default::default()),
    )
    .unwrap();
    let mut ours: Vec<(String, [[i64; 3]; 3])> = Vec::new();
    for (f, face) in o.mesh.faces.iter().enumerate() {
        let key = face.map(|v| {
            (o.mesh.positions[v as usize] * 1000.0)
                .round()
                .as_i64vec3()
                .to_array()
        });
        ours.push((o.groups[o.face_groups[f] as usize].clone(), key));
    }
    let mut theirs = Vec::new();
    for model in &models {
        let p = &model.mesh.positions;
        for t in model.mesh.indices.chunks(3) {
            let key = [0, 1, 2].map(|k| {
                let i = t[k] as usize * 3;
                Vec3::new(p[i], p[i + 1], p[i + 2])
            });
            let key = key.map(|v| (v * 1000.0).round().as_i64vec3().to_array());
            theirs.push((model.name.clone(), key));
        }
    }
    ours.sort();
    theirs.sort();
    assert_eq!(ours, theirs);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn obj_errors_name_file_and_line() {
    let cases = [
        ("v 0 0 0\nv 1 0\n", "line 2"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4"),
        ("v 0 0 0\nv 1 0 0\nf 1 2\n", "at least 3"),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\nf 1 2 3\n",
            "line 6",
        ),
        ("v 0 0 nan\n", "line 1"),
        ("v 0 0 0\nf 0 1 1\n", "line 2"),
    ];
    for (text, needle) in cases {
        let e = parse_obj(text, Path::new("bad/file.obj"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad/file.obj") && e.contains(needle),
            "{e:?} lacks {needle:?}"
        );
    }
    let e = read_obj(Path::new("/nonexistent/x.obj"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/x.obj"));
}

// ---------------------------------------------------------------- CSR

#[test]
fn csr_matrix_assembles_and_applies() {
    let a = CsrMatrix::from_triplets(
        3,
        3,
        [
            (0, 0, 2.0),
            (0, 2, 1.0),
            (1, 1, 3.0),
            (0, 0, 1.0),
            (2, 0, -1.0),
        ],
    )
    .unwrap();
    assert_eq!(a.get(0, 0), 3.0);
    assert_eq!(a.nnz(), 4);
    assert_eq!(a.apply(&[1.0, 2.0, 3.0]).unwrap(), vec![6.0, 6.0, -1.0]);
    assert!(a.apply(&[1.0]).is_err());
    assert!(CsrMatrix::from_triplets(2, 2, [(2, 0, 1.0)]).is_err());
    let c = Csr::from_pairs(3, [(2, 5), (0, 1), (2, 4)]).unwrap();
    assert!(Csr::from_pairs(2, [(2, 0)]).is_err());
    assert_eq!(c.row(0), &[1]);
    assert!(c.row(1).is_empty());
    assert_eq!(c.row(2), &[5, 4]);
    assert!(Csr::from_parts(vec![0, 2, 1], vec![0, 0]).is_err());
}

// ---------------------------------------------------------------- GaMeS frames

#[test]
fn face_frame_matches_closed_form() {
    let f = face_frame(
        Vec3::ZERO,
        Vec3::new(3.0, 0.0, 0.0),
        Vec3::new(0.0, 3.0, 0.0),
    );
    let s = std::f32::consts::FRAC_1_SQRT_2;
    assert!((f.centre - Vec3::new(1.0, 1.0, 0.0)).length() < 1e-6);
    assert!((f.rotation.x_axis - Vec3::Z).length() < 1e-6);
    assert!((f.rotation.y_axis - Vec3::new(-s, -s, 0.0)).length() < 1e-6);
    assert!((f.rotation.z_axis - Vec3::new(s, -s, 0.0)).length() < 1e-6);
    assert!((f.lengths[0] - 2f32.sqrt()).abs() < 1e-6);
    assert!((f.lengths[1] - 5f32.sqrt()).abs() < 1e-6);
}

#[test]
fn face_frames_are_rotations_and_rotate_with_the_mesh() {
    let mut rng = StdRng::seed_from_u64(5);
    let q = glam::Quat::from_axis_angle(Vec3::new(1.0, 2.0, -0.5).normalize(), 0.7);
    for _ in 0..200 {
        let p: [Vec3; 3] =
            std::array::from_fn(|_| Vec3::new(rng.random(), rng.random(), rng.random()));
        let f = face_frame(p[0], p[1], p[2]);
        let r = f.rotation;
        assert!((r.transpose() * r - glam::Mat3::IDENTITY).abs_diff_eq(glam::Mat3::ZERO, 1e-5));
        assert!((r.determinant() - 1.0).abs() < 1e-5);
        let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize();
        assert!(r.x_axis.dot(n) > 1.0 - 1e-5);
        assert!(r.y_axis.dot((p[0] - f.centre).normalize()) > 1.0 - 1e-5);
        let g = face_frame(q * p[0], q * p[1], q * p[2]);
        assert!((g.rotation - glam::Mat3::from_quat(q) * r).abs_diff_eq(glam::Mat3::ZERO, 1e-5));
        assert!((g.lengths[0] - f.lengths[0]).abs() < 1e-5);
    }
    // Degenerate faces still get an orthonormal frame.
    for tri in [[Vec3::ZERO; 3], [Vec3::ZERO, Vec3::X, 2.0 * Vec3::X]] {
        let r = face_frame(tri[0], tri[1], tri[2]).rotation;
        assert!((r.determinant() - 1.0).abs() < 1e-5);
    }
    let m = uv_sphere(4, 6, 1.0);
    assert_eq!(face_frames(&m).len(), m.face_count());
}

// ---------------------------------------------------------------- Laplacians

/// Subdivided icosahedron projected to radius `r`.
fn icosphere(subdivisions: usize, r: f32) -> Mesh {
    pica::geometry::icosphere(subdivisions, r)
}

fn jittered_grid(n: usize, seed: u64) -> Mesh {
    let mut rng = StdRng::seed_from_u64(seed);
    let g = grid(n, n, 1.0);
    let pos = g
        .positions
        .iter()
        .map(|p| {
            let interior = p.x > 0.0 && p.y > 0.0 && p.x < (n - 1) as f32 && p.y < (n - 1) as f32;
            if interior {
                *p + 0.3 * Vec3::new(rng.random::<f32>() - 0.5, rng.random::<f32>() - 0.5, 0.0)
            } else {
                *p
            }
        })
        .collect();
    g.with_positions(pos).unwrap()
}

fn is_interior(m: &Mesh) -> Vec<bool> {
    let mut b = vec![true; m.vertex_count()];
    for [x, y] in boundary_edges(m) {
        b[x as usize] = false;
        b[y as usize] = false;
    }
    b
}

#[test]
fn cotangent_laplacian_vanishes_on_linear_functions_of_a_planar_mesh() {
    let m = jittered_grid(9, 1);
    let l = cotangent_laplacian(&m).unwrap();
    let f: Vec<f32> = m
        .positions
        .iter()
        .map(|p| 2.0 * p.x - 3.0 * p.y + 1.0)
        .collect();
    let lf = l.apply(&f).unwrap();
    let interior = is_interior(&m);
    for (v, &y) in lf.iter().enumerate() {
        if interior[v] {
            assert!(y.abs() < 1e-4, "vertex {v}: {y}");
        }
    }
    // Rows sum to zero and the matrix is symmetric.
    let ones = vec![1.0; m.vertex_count()];
    assert!(l.apply(&ones).unwrap().iter().all(|y| y.abs() < 1e-5));
    for i in 0..m.vertex_count() {
        let (cols, vals) = l.row(i);
        for (&j, &w) in cols.iter().zip(vals) {
            assert!((l.get(j as usize, i) - w).abs() < 1e-6);
        }
    }
}

#[test]
fn laplacians_of_a_quadratic_on_the_regular_grid() {
    // Cotangent weights on this grid: 1 on axis edges, 0 on diagonals (opposite right angles),
    // so L(x² + y²) = 4h² and the vertex area is h²: Δf = 4 exactly.
    let h = 0.5;
    let m = grid(6, 6, h);
    let f: Vec<f32> = m.positions.iter().map(|p| p.x * p.x + p.y * p.y).collect();
    let lc = cotangent_laplacian(&m).unwrap().apply(&f).unwrap();
    let area = vertex_areas(&m);
    // Uniform: the 6 neighbours (±x, ±y, ±(x + y)) give Σ (f_j − f_i) = 8h², divided by 6.
    let lu = uniform_laplacian(&m).unwrap().apply(&f).unwrap();
    let interior = is_interior(&m);
    for v in 0..m.vertex_count() {
        if interior[v] {
            assert!(
                (lc[v] / area[v] - 4.0).abs() < 1e-4,
                "{v}: {}",
                lc[v] / area[v]
            );
            assert!((lu[v] - 8.0 * h * h / 6.0).abs() < 1e-5, "{v}: {}", lu[v]);
        }
    }
    let lin: Vec<f32> = m.positions.iter().map(|p| p.x - 2.0 * p.y).collect();
    let lu = uniform_laplacian(&m).unwrap().apply(&lin).unwrap();
    assert!((0..m.vertex_count()).all(|v| !interior[v] || lu[v].abs() < 1e-5));
    // Graph Laplacian rows: degree on the diagonal.
    let gl = graph_laplacian(&m).unwrap();
    assert_eq!(gl.get(7, 7), -6.0);
}

#[test]
fn sphere_mean_curvature_normal_points_inward_with_magnitude_two_over_r() {
    let r = 2.0;
    let m = icosphere(3, r);
    let lp = cotangent_laplacian(&m)
        .unwrap()
        .apply_vec3(&m.positions)
        .unwrap();
    let area = vertex_areas_mixed(&m);
    let total: f32 = area.iter().sum();
    assert!((total - surface_area(&m)).abs() < 1e-3 * total);
    let mut worst = 0.0f32;
    for v in 0..m.vertex_count() {
        let hn = lp[v] / area[v];
        let inward = -m.positions[v] / r;
        assert!(hn.normalize().dot(inward) > 0.999, "direction at {v}");
        worst = worst.max((hn.length() * r / 2.0 - 1.0).abs());
    }
    assert!(worst < 1e-3, "worst relative error of |H n| {worst}");
}

#[test]
fn cotangent_laplacian_is_minus_the_area_gradient() {
    // ∇_{x_i} Area = Σ_j w_ij (x_i − x_j) = −(L x)_i holds exactly on any mesh.
    let mut rng = StdRng::seed_from_u64(9);
    let m = icosphere(1, 1.0);
    let pos: Vec<Vec3> = m
        .positions
        .iter()
        .map(|p| *p * (1.0 + 0.2 * rng.random::<f32>()))
        .collect();
    let m = m.with_positions(pos).unwrap();
    let area64 = |pos: &[[f64; 3]]| -> f64 {
        m.faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|v| pos[v as usize]);
                let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let w = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
                let x = [
                    u[1] * w[2] - u[2] * w[1],
                    u[2] * w[0] - u[0] * w[2],
                    u[0] * w[1] - u[1] * w[0],
                ];
                0.5 * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
            })
            .sum()
    };
    let lp = cotangent_laplacian(&m)
        .unwrap()
        .apply_vec3(&m.positions)
        .unwrap();
    let base: Vec<[f64; 3]> = m
        .positions
        .iter()
        .map(|p| p.as_dvec3().to_array())
        .collect();
    let eps = 1e-6;
    for v in [0usize, 5, 17, 33] {
        for k in 0..3 {
            let mut plus = base.clone();
            let mut minus = base.clone();
            plus[v][k] += eps;
            minus[v][k] -= eps;
            let fd = (area64(&plus) - area64(&minus)) / (2.0 * eps);
            assert!(
                (fd + lp[v][k] as f64).abs() < 1e-4,
                "v{v} k{k}: fd {fd} vs {}",
                -lp[v][k]
            );
        }
    }
}

// ---------------------------------------------------------------- barycentric sampling

#[test]
fn spread_layouts_are_inside_and_deterministic() {
    for k in 1..=MAX_LAYOUT_POINTS {
        let l = spread_layout(k).unwrap();
        assert_eq!(l.len(), k);
        assert_eq!(l, spread_layout(k).unwrap());
        for b in &l {
            assert!(b.iter().all(|&w| w > 0.0 && w < 1.0), "k={k}: {b:?}");
            assert!((b.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
    }
    let c = spread_layout(1).unwrap()[0];
    assert!(c.iter().all(|&w| (w - 1.0 / 3.0).abs() < 1e-3), "{c:?}");
    assert!(spread_layout(0).is_err() && spread_layout(17).is_err());
}

#[test]
fn default_layout_of_13_points_covers_the_triangle() {
    // Work in the equilateral triangle of side 1 (area √3/4).
    let to2 = |b: [f32; 3]| glam::Vec2::new(b[1] + 0.5 * b[2], 0.866_025_4 * b[2]);
    let l = spread_layout(DEFAULT_POINTS_PER_FACE).unwrap();
    let pts: Vec<glam::Vec2> = l.iter().map(|&b| to2(b)).collect();
    // Hexagonal packing of k points in area A has spacing sqrt(2A / (√3 k)).
    let spacing = (2.0 * 0.433_012_7 / (3f32.sqrt() * 13.0)).sqrt();
    let min_pair = (0..13)
        .flat_map(|i| (i + 1..13).map(move |j| (i, j)))
        .map(|(i, j)| pts[i].distance(pts[j]))
        .fold(f32::INFINITY, f32::min);
    assert!(
        min_pair > 0.6 * spacing,
        "min pair {min_pair} vs spacing {spacing}"
    );
    // Covering radius: every point of the triangle is near a sample.
    let mut worst = 0.0f32;
    for i in 0..=40 {
        for j in 0..=40 - i {
            let b = [
                1.0 - (i + j) as f32 / 40.0,
                i as f32 / 40.0,
                j as f32 / 40.0,
            ];
            let q = to2(b);
            let d = pts
                .iter()
                .map(|p| p.distance(q))
                .fold(f32::INFINITY, f32::min);
            worst = worst.max(d);
        }
    }
    assert!(
        worst < 1.1 * spacing,
        "covering radius {worst} vs spacing {spacing}"
    );
    let mean = pts.iter().copied().sum::<glam::Vec2>() / 13.0;
    assert!(
        mean.distance(glam::Vec2::new(0.5, 0.288_675_1)) < 0.03,
        "{mean}"
    );
}

#[test]
fn face_samples_lie_on_their_faces() {
    let m = uv_sphere(5, 8, 1.0);
    let bvh = TriangleBvh::new(&m).unwrap();
    for layout in [
        BaryLayout::default(),
        BaryLayout::Spread(3),
        BaryLayout::Random {
            per_face: 4,
            seed: 2,
        },
    ] {
        let s = sample_faces(m.face_count(), layout).unwrap();
        let k = match layout {
            BaryLayout::Spread(k) => k,
            BaryLayout::Random { per_face, .. } => per_face,
        };
        assert_eq!(s.len(), k * m.face_count());
        let pos = s.positions(&m).unwrap();
        for (i, p) in pos.iter().enumerate() {
            let [a, b, c] = m.triangle(s.face[i] as usize);
            let (q, _) = closest_point_on_triangle(*p, a, b, c);
            assert!(q.distance(*p) < 1e-5);
            assert!(bvh.closest_point(*p).unwrap().distance < 1e-5);
        }
    }
    let s = sample_faces(2, BaryLayout::Spread(2)).unwrap();
    assert!(
        s.positions(&Mesh::new(vec![Vec3::ZERO; 3], vec![[0, 1, 2]]).unwrap())
            .is_err()
    );
}

#[test]
fn random_barycentrics_are_seeded_and_uniform() {
    let a = sample_faces(
        3000,
        BaryLayout::Random {
            per_face: 10,
            seed: 1,
        },
    )
    .unwrap();
    let b = sample_faces(
        3000,
        BaryLayout::Random {
            per_face: 10,
            seed: 1,
        },
    )
    .unwrap();
    let c = sample_faces(
        3000,
        BaryLayout::Random {
            per_face: 10,
            seed: 2,
        },
    )
    .unwrap();
    assert_eq!(a, b);
    assert_ne!(a.bary, c.bary);
    let n = a.len() as f32;
    let mean: [f32; 3] = std::array::from_fn(|k| a.bary.iter().map(|b| b[k]).sum::<f32>() / n);
    assert!(
        mean.iter().all(|&m| (m - 1.0 / 3.0).abs() < 0.01),
        "{mean:?}"
    );
    // The corner sub-triangle b0 > 1/2 holds a quarter of the area.
    let corner = a.bary.iter().filter(|b| b[0] > 0.5).count() as f32 / n;
    assert!((corner - 0.25).abs() < 0.01, "{corner}");
    assert!(
        a.bary
            .iter()
            .all(|b| b.iter().all(|&w| (0.0..=1.0).contains(&w)))
    );
    assert!(
        sample_faces(
            3,
            BaryLayout::Random {
                per_face: 0,
                seed: 0
            }
        )
        .is_err()
    );
}

// ---------------------------------------------------------------- BFS-parity coarsening

#[test]
fn coarsening_matches_the_networkx_reference() {
    // tests/fixtures/coarse_reference.json is written by scripts/coarse_reference.py, which runs
    // HOOD's construction with networkx shortest paths per pair.
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/coarse_reference.json"),
    )
    .unwrap();
    let fx: serde_json::Value = serde_json::from_str(&text).unwrap();
    let n = fx["vertex_count"].as_u64().unwrap() as usize;
    let faces: Vec<[u32; 3]> = serde_json::from_value(fx["faces"].clone()).unwrap();
    let m = Mesh::new(vec![Vec3::ZERO; n], faces).unwrap();
    let adj = vertex_vertex_adjacency(&m);
    let centers: Vec<Vec<u32>> = serde_json::from_value(fx["centers"].clone()).unwrap();
    assert_eq!(graph_centers(&adj), centers);
    let centres = default_centres(&adj);
    let h = coarsen(&adj, &centres, 3).unwrap();
    let levels = fx["levels"].as_array().unwrap();
    assert_eq!(h.levels.len(), levels.len());
    for (got, want) in h.levels.iter().zip(levels) {
        let edges: Vec<[u32; 2]> = serde_json::from_value(want["edges"].clone()).unwrap();
        let nodes: Vec<u32> = serde_json::from_value(want["nodes"].clone()).unwrap();
        assert_eq!(got.edges, edges);
        assert_eq!(got.nodes, nodes);
    }
    // Centres may be given in any order.
    let mut rev = centres.clone();
    rev.reverse();
    assert_eq!(coarsen(&adj, &rev, 3).unwrap(), h);
}

fn hop_distances(adj: &Csr, from: u32) -> Vec<u32> {
    bfs_distances(adj, &[from])
}

#[test]
fn coarsening_properties_on_a_grid() {
    let m = grid(24, 20, 1.0);
    let adj = vertex_vertex_adjacency(&m);
    let centres = default_centres(&adj);
    assert_eq!(centres.len(), 1);
    let h = coarsen(&adj, &centres, 3).unwrap();
    let mut prev_nodes: Vec<u32> = (0..m.vertex_count() as u32).collect();
    let mut prev_adj = adj.clone();
    for (li, level) in h.levels.iter().enumerate() {
        let kept: std::collections::HashSet<u32> = level.nodes.iter().copied().collect();
        // Kept nodes are a subset of the previous level's, roughly half of them.
        assert!(
            level
                .nodes
                .iter()
                .all(|v| prev_nodes.binary_search(v).is_ok())
        );
        let ratio = level.nodes.len() as f32 / prev_nodes.len() as f32;
        assert!((0.35..0.65).contains(&ratio), "level {li}: ratio {ratio}");
        // Every previous-level node is within one hop (in the previous graph) of a kept node.
        for &v in &prev_nodes {
            let near =
                kept.contains(&v) || prev_adj.row(v as usize).iter().any(|w| kept.contains(w));
            assert!(near, "level {li}: node {v} has no kept neighbour");
        }
        // Edges join kept nodes 1 or 2 hops apart in the previous graph, mostly 2.
        let mut two = 0;
        for &[a, b] in &level.edges {
            assert!(kept.contains(&a) && kept.contains(&b));
            let d = hop_distances(&prev_adj, a)[b as usize];
            assert!(d == 1 || d == 2, "level {li}: edge {a}-{b} spans {d}");
            two += (d == 2) as usize;
        }
        assert!(
            two * 2 > level.edges.len(),
            "level {li}: {two} of {}",
            level.edges.len()
        );
        // The coarse graph stays connected over its kept nodes, and spans 2^(l+1) fine hops at most.
        let cadj = edges_to_adjacency(m.vertex_count(), &level.edges);
        let d = hop_distances(&cadj, centres[0]);
        assert!(
            level.nodes.iter().all(|&v| d[v as usize] != u32::MAX),
            "level {li} connected"
        );
        for &[a, b] in &level.edges {
            assert!(hop_distances(&adj, a)[b as usize] <= 2 << li);
        }
        prev_nodes = level.nodes.clone();
        prev_adj = cadj;
    }
    // vertex_level is the deepest level touching each vertex.
    for v in 0..m.vertex_count() as u32 {
        let deepest = h
            .levels
            .iter()
            .rposition(|l| l.edges.iter().any(|e| e.contains(&v)))
            .map_or(0, |i| i + 1);
        assert_eq!(h.vertex_level[v as usize] as usize, deepest);
    }
    assert_eq!(h.directed_edges(0).len(), 2 * h.levels[0].edges.len());
}

#[test]
fn coarsening_handles_components_independently() {
    let a = grid(9, 7, 1.0);
    let b = grid(6, 6, 1.0);
    let off = a.vertex_count() as u32;
    let mut pos = a.positions.clone();
    pos.extend(b.positions.iter().map(|p| *p + Vec3::new(20.0, 0.0, 0.0)));
    let mut faces = a.faces.clone();
    faces.extend(b.faces.iter().map(|f| f.map(|v| v + off)));
    let both = Mesh::new(pos, faces).unwrap();
    let adj = vertex_vertex_adjacency(&both);
    let centres = default_centres(&adj);
    assert_eq!(centres.len(), 2);
    let h = coarsen(&adj, &centres, 2).unwrap();
    let ha = coarsen(&vertex_vertex_adjacency(&a), &[centres[0]], 2).unwrap();
    let hb = coarsen(&vertex_vertex_adjacency(&b), &[centres[1] - off], 2).unwrap();
    for l in 0..2 {
        let mut want = ha.levels[l].edges.clone();
        want.extend(hb.levels[l].edges.iter().map(|e| e.map(|v| v + off)));
        want.sort_unstable();
        assert_eq!(h.levels[l].edges, want);
    }
    // Wrong centre sets are rejected with a reason.
    let e = coarsen(&adj, &centres[..1], 2).unwrap_err().to_string();
    assert!(e.contains("component"), "{e}");
    assert!(coarsen(&adj, &[centres[0], centres[0] + 1], 2).is_err());
    assert!(coarsen(&adj, &[centres[0], 10_000], 2).is_err());
}

#[test]
fn graph_centres_of_paths() {
    let path = |n: u32| {
        let edges: Vec<[u32; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
        edges_to_adjacency(n as usize, &edges)
    };
    assert_eq!(graph_centers(&path(5)), vec![vec![2]]);
    assert_eq!(graph_centers(&path(4)), vec![vec![1, 2]]);
}

#[test]
fn sweep_centres_are_near_the_exact_centre() {
    let path = |n: u32| {
        let edges: Vec<[u32; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
        edges_to_adjacency(n as usize, &edges)
    };
    assert_eq!(sweep_centres(&path(7)), vec![3]);
    let m = grid(15, 11, 1.0);
    let adj = vertex_vertex_adjacency(&m);
    let ecc = |v: u32| bfs_distances(&adj, &[v]).into_iter().max().unwrap();
    let exact = ecc(default_centres(&adj)[0]);
    let c = sweep_centres(&adj);
    assert_eq!(c.len(), 1);
    assert!(ecc(c[0]) <= exact + 1, "{} vs {exact}", ecc(c[0]));
}

#[test]
fn signed_distance_uses_the_interpolated_normal() {
    let m = uv_sphere(16, 32, 1.0);
    let bvh = TriangleBvh::new(&m).unwrap();
    let normals = vertex_normals(&m);
    for q in [
        Vec3::new(0.3, 0.2, 0.1),
        Vec3::new(0.0, 1.3, 0.2),
        Vec3::new(-0.7, 0.1, 0.75),
    ] {
        let cp = bvh.closest_point(q).unwrap();
        let sd = cp.signed_distance(q, &m.faces, &normals);
        assert_eq!(sd.signum(), (q.length() - 1.0).signum(), "{q}: {sd}");
        assert!((sd.abs() - cp.distance).abs() < 1e-7);
        let n = cp.interpolate(&m.faces, &normals);
        assert!(n.normalize().dot(cp.point.normalize()) > 0.99);
    }
}

// ---------------------------------------------------------------- tensor versions

#[allow(deprecated)]
fn cpu() -> burn::tensor::Device {
    burn::tensor::Device::ndarray()
}

fn tensor_vec(t: burn::tensor::Tensor<3>) -> Vec<f32> {
    t.into_data().try_into_vec_as::<f32>().unwrap()
}

fn bumpy_mesh() -> Mesh {
    let m = icosphere(1, 1.0);
    let pos = m
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| *p * (1.0 + 0.15 * ((i * 7919) % 13) as f32 / 13.0))
        .collect();
    m.with_positions(pos).unwrap()
}

#[test]
fn tensor_frames_and_normals_match_host() {
    let m = bumpy_mesh();
    let dev = cpu();
    let idx = FaceIndex::new(&m.faces, &dev);
    let pos = points_tensor(&m.positions, &dev);
    let host = face_frames(&m);
    let t = face_frames_tensor(&pos, &idx).unwrap();
    let rot = tensor_vec(t.rotation);
    let len = t.lengths.into_data().try_into_vec_as::<f32>().unwrap();
    let centre = tensor_points(t.centre).unwrap();
    for (f, h) in host.iter().enumerate() {
        let cols = h.rotation.to_cols_array_2d();
        for (k, col) in cols.iter().enumerate() {
            for (i, &x) in col.iter().enumerate() {
                assert!(
                    (rot[f * 9 + i * 3 + k] - x).abs() < 1e-5,
                    "face {f} r{} [{i}]",
                    k + 1
                );
            }
        }
        assert!((len[2 * f] - h.lengths[0]).abs() < 1e-6);
        assert!((len[2 * f + 1] - h.lengths[1]).abs() < 1e-6);
        assert!((centre[f] - h.centre).length() < 1e-6);
    }
    let n = tensor_points(face_normals_tensor(&pos, &idx).unwrap()).unwrap();
    for (a, b) in n.iter().zip(face_normals(&m)) {
        assert!((*a - b).length() < 1e-5);
    }
    // Anchored points: barycentric interpolation plus the normal offset.
    let s = sample_faces(m.face_count(), BaryLayout::Spread(4)).unwrap();
    let faces = burn::tensor::Tensor::<1, burn::tensor::Int>::from_data(
        burn::tensor::TensorData::new(
            s.face.iter().map(|&f| f as i64).collect::<Vec<_>>(),
            [s.len()],
        ),
        &dev,
    );
    let bary = burn::tensor::Tensor::<2>::from_data(
        burn::tensor::TensorData::new(
            s.bary.iter().flatten().copied().collect::<Vec<f32>>(),
            [s.len(), 3],
        ),
        &dev,
    );
    let delta = burn::tensor::Tensor::<2>::full([s.len(), 1], 0.01, &dev);
    let bad = anchored_points_tensor(
        &pos,
        &idx,
        faces.clone(),
        bary.clone().narrow(1, 0, 2),
        None,
    );
    assert!(bad.is_err());
    assert!(face_frames_tensor(&pos.clone().narrow(0, 0, 5), &idx).is_err());
    let x = anchored_points_tensor(&pos, &idx, faces, bary, Some(delta)).unwrap();
    let x = tensor_points(x).unwrap();
    let host_x = s.positions(&m).unwrap();
    let normals = face_normals(&m);
    for i in 0..s.len() {
        let want = host_x[i] + 0.01 * normals[s.face[i] as usize];
        assert!((x[i] - want).length() < 1e-5);
    }
}

#[test]
fn tensor_frames_gradients_match_finite_differences() {
    use burn::tensor::{Tensor, TensorData};
    let m = bumpy_mesh();
    let dev = cpu().autodiff();
    let idx = FaceIndex::new(&m.faces, &dev);
    let f = m.face_count();
    // Fixed random weights make a scalar loss of every output.
    let mut rng = StdRng::seed_from_u64(21);
    let w_rot: Vec<f32> = (0..f * 9).map(|_| rng.random::<f32>() - 0.5).collect();
    let w_len: Vec<f32> = (0..f * 2).map(|_| rng.random::<f32>() - 0.5).collect();
    let w_rot = Tensor::<3>::from_data(TensorData::new(w_rot, [f, 3, 3]), &dev);
    let w_len = Tensor::<2>::from_data(TensorData::new(w_len, [f, 2]), &dev);
    let loss = |pos: &Tensor<2>| {
        let t = face_frames_tensor(pos, &idx).unwrap();
        (t.rotation * w_rot.clone()).sum() + (t.lengths * w_len.clone()).sum()
    };
    let pos = points_tensor(&m.positions, &dev).require_grad();
    let grads = loss(&pos).backward();
    let g = pos
        .grad(&grads)
        .unwrap()
        .into_data()
        .try_into_vec_as::<f32>()
        .unwrap();
    let scalar = |p: &[Vec3]| -> f64 {
        loss(&points_tensor(p, &dev))
            .into_data()
            .try_into_vec_as::<f32>()
            .unwrap()[0] as f64
    };
    let h = 1e-3;
    for v in [0usize, 7, 20, 41] {
        for k in 0..3 {
            let mut plus = m.positions.clone();
            let mut minus = m.positions.clone();
            plus[v][k] += h;
            minus[v][k] -= h;
            let fd = (scalar(&plus) - scalar(&minus)) / (2.0 * h as f64);
            let an = g[v * 3 + k] as f64;
            assert!(
                (fd - an).abs() < 2e-2 * an.abs().max(1.0),
                "v{v} k{k}: fd {fd} vs {an}"
            );
        }
    }
}

#[test]
fn faces_with_repeated_indices_are_ignored_by_topology() {
    let m = Mesh::new(
        vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
        vec![[0, 1, 2], [0, 2, 3], [2, 2, 0]],
    )
    .unwrap();
    assert_eq!(
        unique_edges(&m),
        vec![[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]
    );
    let h = hinges(&m);
    assert_eq!(h.len(), 1);
    assert_eq!(h[0].faces, [0, 1]);
    assert_eq!(boundary_loops(&m), vec![vec![0, 1, 2, 3]]);
    assert!(face_adjacency(&m).row(2).is_empty());
    assert_eq!(vertex_face_adjacency(&m).row(2), &[0, 1, 2]);
}

#[test]
fn obj_accepts_common_variants() {
    // CRLF line ends, `v/vt/vn` and `v//vn` corners, comments after data, `o` then `g` (the
    // empty `o` group is dropped), vertex colours after xyz, negative texture indices.
    let text = "o thing\r\ng body # the body\r\nv 0 0 0 1 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nv 1 1 0\r\n\
                vn 0 0 1\r\nvt 0 0\r\nvt 1 0\r\nvt 0 1\r\n\
                f 1/1/1 2/2/1 3/3/1\r\ns off\r\nusemtl skin\r\nf 2/-2/1 4/-2/1 3/-1/1\r\n";
    let o = parse_obj(text, Path::new("variants.obj")).unwrap();
    assert_eq!(o.groups, vec!["body".to_string()]);
    assert_eq!(o.mesh.faces, vec![[0, 1, 2], [1, 3, 2]]);
    assert_eq!(o.uvs.as_ref().unwrap().faces, vec![[0, 1, 2], [1, 1, 2]]);
    let o = parse_obj(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//1 2//1 3//1\n",
        Path::new("n.obj"),
    )
    .unwrap();
    assert!(o.uvs.is_none());
    assert_eq!(o.groups, vec!["default".to_string()]);
    // A vertex-only file is a valid point set.
    let o = parse_obj("v 0 0 0\n", Path::new("p.obj")).unwrap();
    assert_eq!((o.mesh.vertex_count(), o.mesh.face_count()), (1, 0));
    // Texture index out of range.
    let e = parse_obj(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/1\n",
        Path::new("t.obj"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("t.obj") && e.contains("line 5") && e.contains("texture"),
        "{e}"
    );
    // Writing checks its own invariants.
    let mut bad = ObjMesh::from_mesh(uv_sphere(3, 4, 1.0));
    bad.face_groups.pop();
    assert!(obj_string(&bad).is_err());
}

/// A unit cube; square `q` is split along one diagonal or the other by bit `q` of `split`.
fn cube(split: u8) -> Mesh {
    let pos: Vec<Vec3> = (0..8)
        .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
        .collect();
    // Quads with outward CCW order.
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let mut faces = Vec::new();
    for (qi, [a, b, c, d]) in quads.into_iter().enumerate() {
        if split >> qi & 1 == 0 {
            faces.extend([[a, b, c], [a, c, d]]);
        } else {
            faces.extend([[a, b, d], [b, c, d]]);
        }
    }
    Mesh::new(pos, faces).unwrap()
}

#[test]
fn angle_weighted_normals_ignore_the_triangulation() {
    let masks = [0u8, 0b010101, 0b000111, 0b111111, 0b100110];
    for split in masks {
        let m = cube(split);
        let n = vertex_normals_angle_weighted(&m);
        for (p, n) in m.positions.iter().zip(&n) {
            let want = (*p - Vec3::splat(0.5)).normalize();
            assert!(
                (*n - want).length() < 1e-5,
                "split {split:b}: {n} vs {want} at {p}"
            );
        }
    }
    // Area weighting does depend on it: some cube corner is off the diagonal direction.
    let off = masks.iter().any(|&split| {
        let m = cube(split);
        m.positions
            .iter()
            .zip(vertex_normals(&m))
            .any(|(p, n)| (n - (*p - Vec3::splat(0.5)).normalize()).length() > 1e-3)
    });
    assert!(off);
}

#[test]
fn radius_batch_matches_single_queries() {
    let m = uv_sphere(10, 20, 1.0);
    let tree = PointTree::new(&m.positions).unwrap();
    let queries: Vec<Vec3> = m.positions.iter().map(|p| *p * 1.05).collect();
    let batch = tree.within_batch(&queries, 0.3).unwrap();
    for (q, b) in queries.iter().zip(&batch) {
        assert_eq!(*b, tree.within(*q, 0.3));
        assert!(!b.is_empty() && b.iter().all(|n| n.distance <= 0.3));
    }
    assert!(tree.within_batch(&[Vec3::NAN], 0.3).is_err());
}

#[test]
fn bowtie_boundary_edges_each_lie_on_one_loop() {
    // Two triangles sharing only vertex 2, plus a third sharing only vertex 0 with the first.
    let m = Mesh::new(
        vec![
            Vec3::ZERO,
            Vec3::X,
            Vec3::new(0.5, 1.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::new(1.0, 2.0, 0.0),
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(0.0, -1.0, 0.0),
        ],
        vec![[0, 1, 2], [2, 4, 3], [0, 5, 6]],
    )
    .unwrap();
    let loops = boundary_loops(&m);
    let mut seen: Vec<[u32; 2]> = loops
        .iter()
        .flat_map(|l| (0..l.len()).map(move |i| [l[i], l[(i + 1) % l.len()]]))
        .collect();
    seen.sort_unstable();
    let mut want = boundary_edges(&m);
    want.sort_unstable();
    assert_eq!(seen, want);
    assert_eq!(loops.iter().map(Vec::len).sum::<usize>(), 9);
}

/// The BVH's any-hit ray query agrees with testing every triangle, on random soups and
/// surfaces, for random rays and parameter windows (including rays starting on the surface).
#[test]
fn bvh_ray_hits_match_every_triangle_tested() {
    let mut rng = StdRng::seed_from_u64(31);
    let mut hits = 0;
    let mut total = 0;
    for n_faces in [1, 7, 60, 400] {
        let mesh = random_mesh(&mut rng, n_faces);
        let bvh = TriangleBvh::new(&mesh).unwrap();
        let tris: Vec<[Vec3; 3]> = (0..mesh.face_count()).map(|f| mesh.triangle(f)).collect();
        for q in 0..400 {
            let origin = if q % 4 == 0 {
                // On a triangle: the start of a visibility ray.
                let t = tris[rng.random_range(0..tris.len())];
                (t[0] + t[1] + t[2]) / 3.0
            } else {
                Vec3::new(rng.random(), rng.random(), rng.random()) * 3.0 - 1.5
            };
            let mut dir = Vec3::new(rng.random(), rng.random(), rng.random()) * 2.0 - 1.0;
            if q % 7 == 0 {
                dir.y = 0.0; // axis-parallel components exercise the slab test's zero guard
            }
            let dir = dir.normalize_or(Vec3::X);
            let (t_min, t_max) = if q % 3 == 0 { (1e-4, 0.5) } else { (0.0, 10.0) };
            let brute = tris
                .iter()
                .any(|t| ray_triangle(origin, dir, t).is_some_and(|d| d > t_min && d <= t_max));
            assert_eq!(
                bvh.ray_hits(origin, dir, t_min, t_max),
                brute,
                "{n_faces} faces, ray {q}: {origin} + t {dir}, t in ({t_min}, {t_max}]"
            );
            hits += usize::from(brute);
            total += 1;
        }
    }
    // Both outcomes occur often enough for the comparison to mean something.
    assert!(
        hits > total / 10 && hits < total * 9 / 10,
        "{hits} of {total}"
    );
    // A ray through a unit square's two triangles from above, and one beside it.
    let square = Mesh::new(
        vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(0.0, 0.0, 1.0),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
    .unwrap();
    let bvh = TriangleBvh::new(&square).unwrap();
    assert!(bvh.ray_hits(Vec3::new(0.3, 1.0, 0.6), -Vec3::Y, 0.0, 2.0));
    assert!(!bvh.ray_hits(Vec3::new(0.3, 1.0, 0.6), -Vec3::Y, 0.0, 0.9));
    assert!(!bvh.ray_hits(Vec3::new(1.3, 1.0, 0.6), -Vec3::Y, 0.0, 2.0));
    assert!(!bvh.ray_hits(Vec3::new(0.3, 1.0, 0.6), Vec3::Y, 0.0, 2.0));
}
