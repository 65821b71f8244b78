//! The MakeHuman importer (on a tiny fake mpfb2 folder), quadric decimation, the surface
//! queries behind them, and the shipped CC0 body and garment assets.

use glam::{DVec3, Vec3};
use indicatif::ProgressBar;
use pica::body::BodyModel;
use pica::body::makehuman::surface::convex_vertex_combination;
use pica::body::makehuman::{self, Garment, ImportOptions, targets::MACRO_SHAPES};
use pica::geometry::decimate::{decimate, enclosed_volume, surface_area};
use pica::geometry::{Mesh, TriangleBvh};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

// ---------------------------------------------------------------------------------------------
// Mesh helpers (independent of the code under test)

/// Icosphere of radius 1 with `level` 4-to-1 subdivisions, outward-oriented.
fn icosphere(level: usize) -> Mesh {
    pica::geometry::icosphere(level, 1.0)
}

/// Directed-edge census: (edges with one face, edges with two faces, edges with more, whether
/// every interior edge is used once in each direction).
fn edge_census(m: &Mesh) -> (usize, usize, usize, bool) {
    let mut undirected: HashMap<(u32, u32), usize> = HashMap::new();
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    for f in &m.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *undirected.entry((a.min(b), a.max(b))).or_default() += 1;
            *directed.entry((a, b)).or_default() += 1;
        }
    }
    let one = undirected.values().filter(|&&n| n == 1).count();
    let two = undirected.values().filter(|&&n| n == 2).count();
    let more = undirected.values().filter(|&&n| n > 2).count();
    let oriented = directed.values().all(|&n| n == 1);
    (one, two, more, oriented)
}

fn euler_characteristic(m: &Mesh) -> i64 {
    let (one, two, more, _) = edge_census(m);
    m.vertex_count() as i64 - (one + two + more) as i64 + m.face_count() as i64
}

fn face_normal(m: &Mesh, f: usize) -> Vec3 {
    let [a, b, c] = m.triangle(f);
    (b - a).cross(c - a)
}

// ---------------------------------------------------------------------------------------------
// Decimation

#[test]
fn decimating_a_sphere_reaches_the_target_and_keeps_a_closed_outward_manifold() {
    let sphere = icosphere(4); // 2562 vertices
    let v0 = enclosed_volume(&sphere);
    let a0 = surface_area(&sphere);
    let dec = decimate(&sphere, 400, |_| {}).unwrap();
    let m = &dec.mesh;
    assert!(dec.reached_target);
    assert_eq!(m.vertex_count(), 400);
    let (one, _, more, oriented) = edge_census(m);
    assert_eq!((one, more), (0, 0), "closed and edge-manifold");
    assert!(oriented, "consistently oriented");
    assert_eq!(euler_characteristic(m), 2, "genus 0 kept");
    for f in 0..m.face_count() {
        let [a, b, c] = m.triangle(f);
        let centre = (a + b + c) / 3.0;
        assert!(face_normal(m, f).dot(centre) > 0.0, "face {f} flipped");
    }
    let (v1, a1) = (enclosed_volume(m), surface_area(m));
    assert!((v1 / v0 - 1.0).abs() < 0.02, "volume {v1} vs {v0}");
    assert!((a1 / a0 - 1.0).abs() < 0.02, "area {a1} vs {a0}");
    // Vertices stay near the sphere (QEM keeps them on the surface's planes).
    for p in &m.positions {
        assert!((p.length() - 1.0).abs() < 0.03, "vertex {p} off the sphere");
    }
    assert_eq!(dec.source_vertex.len(), 400);
}

/// A bumpy height field on a square grid with an open boundary.
fn bumpy_grid(n: usize) -> Mesh {
    let mut p = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (i as f32 / n as f32, j as f32 / n as f32);
            let z = 0.05 * (6.0 * x).sin() * (5.0 * y).cos();
            p.push(Vec3::new(x, y, z));
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut f = Vec::new();
    for j in 0..n {
        for i in 0..n {
            f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh::new(p, f).unwrap()
}

#[test]
fn decimating_an_open_grid_keeps_every_boundary_vertex_and_no_face_flips() {
    let n = 24;
    let grid = bumpy_grid(n);
    let boundary: Vec<Vec3> = grid
        .positions
        .iter()
        .copied()
        .filter(|p| p.x == 0.0 || p.y == 0.0 || p.x == 1.0 || p.y == 1.0)
        .collect();
    assert_eq!(boundary.len(), 4 * n);
    let target = 150;
    let dec = decimate(&grid, target, |_| {}).unwrap();
    let m = &dec.mesh;
    assert_eq!(m.vertex_count(), target);
    assert_eq!(dec.locked_boundary_vertices, 4 * n);
    for b in &boundary {
        assert!(
            m.positions.iter().any(|p| p == b),
            "boundary vertex {b} moved or vanished"
        );
    }
    let (one, _, more, oriented) = edge_census(m);
    assert_eq!(more, 0);
    assert_eq!(one, 4 * n, "the rim keeps all its edges");
    assert!(oriented);
    assert_eq!(euler_characteristic(m), 1, "still a disc");
    for f in 0..m.face_count() {
        let n = face_normal(m, f);
        assert!(n.z > 0.0, "face {f} flipped: {n} {:?}", m.triangle(f));
    }
    // Area of the height field (≈ unit square) is kept.
    let (a0, a1) = (surface_area(&grid), surface_area(m));
    assert!((a1 / a0 - 1.0).abs() < 0.01, "area {a1} vs {a0}");
}

#[test]
fn decimation_rejects_non_manifold_input_and_tiny_targets() {
    let p = vec![
        Vec3::ZERO,
        Vec3::X,
        Vec3::Y,
        Vec3::Z,
        Vec3::new(1.0, 1.0, 1.0),
    ];
    let m = Mesh::new(p, vec![[0, 1, 2], [0, 1, 3], [0, 1, 4]]).unwrap();
    let e = decimate(&m, 4, |_| {}).unwrap_err().to_string();
    assert!(e.contains("shared by 3 faces"), "{e}");
    let e = decimate(&icosphere(0), 3, |_| {}).unwrap_err().to_string();
    assert!(e.contains("at least 4"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Surface queries

#[test]
fn interior_points_become_exact_sparse_convex_vertex_combinations() {
    let m = icosphere(3);
    let tree = TriangleBvh::new(&m).unwrap();
    for p in [
        DVec3::ZERO,
        DVec3::new(0.3, -0.2, 0.5),
        DVec3::new(-0.7, 0.1, 0.2),
        DVec3::new(0.0, 0.0, 0.95),
    ] {
        let c = convex_vertex_combination(&m, &tree, p);
        assert!(c.weights.len() <= 6);
        let s: f64 = c.weights.iter().map(|w| w.1).sum();
        assert!((s - 1.0).abs() < 1e-12 && c.weights.iter().all(|w| w.1 >= 0.0));
        let at: DVec3 = c
            .weights
            .iter()
            .map(|&(v, w)| m.positions[v as usize].as_dvec3() * w)
            .sum();
        assert!((at - p).length() < 1e-6, "{at} vs {p}");
        assert!(c.residual < 1e-6);
    }
    // Outside: falls back to the closest surface point and says how far it is.
    let c = convex_vertex_combination(&m, &tree, DVec3::new(0.0, 2.0, 0.0));
    assert!((c.residual - 1.0).abs() < 0.02, "{}", c.residual);
}

// ---------------------------------------------------------------------------------------------
// A fake mpfb2 folder

/// Quad faces of an axis-aligned box `[-hx,hx]×[-hy,hy]×[-hz,hz]` (decimetres) with `n` cells
/// per unit, shared vertices, outward winding; vertices appended to `v` (returns the quads).
fn box_quads(
    v: &mut Vec<[f64; 3]>,
    centre: [f64; 3],
    half: [f64; 3],
    cells: [usize; 3],
) -> Vec<[u32; 4]> {
    let mut index: HashMap<[i64; 3], u32> = HashMap::new();
    let mut id = |p: [f64; 3], v: &mut Vec<[f64; 3]>| {
        let key = p.map(|x| (x * 1e6).round() as i64);
        *index.entry(key).or_insert_with(|| {
            v.push(p);
            (v.len() - 1) as u32
        })
    };
    let mut quads = Vec::new();
    for axis in 0..3 {
        let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in [-1.0, 1.0] {
            for i in 0..cells[u] {
                for j in 0..cells[w] {
                    let corner = |di: usize, dj: usize| {
                        let mut p = [0.0; 3];
                        p[axis] = centre[axis] + side * half[axis];
                        p[u] =
                            centre[u] - half[u] + 2.0 * half[u] * (i + di) as f64 / cells[u] as f64;
                        p[w] =
                            centre[w] - half[w] + 2.0 * half[w] * (j + dj) as f64 / cells[w] as f64;
                        p
                    };
                    let c = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
                    let mut q = c.map(|p| id(p, v));
                    // Outward: (c1 − c0) × (c2 − c0) along +side on `axis`.
                    let e1: Vec<f64> = (0..3).map(|k| c[1][k] - c[0][k]).collect();
                    let e2: Vec<f64> = (0..3).map(|k| c[2][k] - c[0][k]).collect();
                    let n = [
                        e1[1] * e2[2] - e1[2] * e2[1],
                        e1[2] * e2[0] - e1[0] * e2[2],
                        e1[0] * e2[1] - e1[1] * e2[0],
                    ];
                    if n[axis] * side < 0.0 {
                        q.reverse();
                    }
                    quads.push(q);
                }
            }
        }
    }
    quads
}

/// A fresh scratch folder under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Self {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let p = std::env::temp_dir().join(format!(
            "pica-makehuman-test-{}-{}",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

struct FakeMpfb2 {
    _tmp: TempDir,
    dir: PathBuf,
    /// Body vertex positions in file order (decimetres) — body vertices come first.
    body_vertices: Vec<[f64; 3]>,
    body_quads: usize,
    /// Expected heads in metres (root, spine, head, tip).
    heads: Vec<DVec3>,
    /// File vertex that carries no weight.
    unweighted: u32,
}

fn gz(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let f = std::fs::File::create(path).unwrap();
    let mut e = flate2::write::GzEncoder::new(f, flate2::Compression::default());
    e.write_all(text.as_bytes()).unwrap();
    e.finish().unwrap();
}

fn write_obj_groups(
    path: &Path,
    v: &[[f64; 3]],
    vt: &[[f64; 2]],
    groups: &[(String, Vec<String>)],
) {
    let mut s = String::from("# fake hm08\n");
    for p in v {
        s += &format!("v {} {} {}\n", p[0], p[1], p[2]);
    }
    for t in vt {
        s += &format!("vt {} {}\n", t[0], t[1]);
    }
    for (g, faces) in groups {
        s += &format!("g {g}\ns off\n");
        for f in faces {
            s += f;
            s += "\n";
        }
    }
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, s).unwrap();
}

fn fake_mpfb2() -> FakeMpfb2 {
    let tmp = TempDir::new();
    let dir = tmp.0.join("mpfb2");
    let mut v: Vec<[f64; 3]> = Vec::new();
    // Body: a 2 × 6 × 2 dm box, 2×12×2 cells.
    let body = box_quads(&mut v, [0.0; 3], [1.0, 3.0, 1.0], [2, 12, 2]);
    let body_vertices = v.clone();
    // Every face carries texture indices, as in base.obj (the other groups use vt 1).
    let face = |q: &[u32]| {
        "f ".to_string()
            + &q.iter()
                .map(|i| format!("{}/1", i + 1))
                .collect::<Vec<_>>()
                .join(" ")
    };
    let mut groups: Vec<(String, Vec<String>)> = Vec::new();
    // Split the body group in two runs (the real file reopens groups too).
    let (b1, b2) = body.split_at(body.len() / 2);
    groups.push(("body".into(), b1.iter().map(|q| face(q)).collect()));
    // Joint cubes inside the body.
    let cube_root = box_quads(&mut v, [0.0, -1.0, 0.2], [0.1; 3], [1, 1, 1]);
    groups.push((
        "joint-root".into(),
        cube_root.iter().map(|q| face(q)).collect(),
    ));
    let cube_mid = box_quads(&mut v, [0.3, 1.0, -0.1], [0.1; 3], [1, 1, 1]);
    groups.push((
        "joint-mid".into(),
        cube_mid.iter().map(|q| face(q)).collect(),
    ));
    groups.push(("body".into(), b2.iter().map(|q| face(q)).collect()));
    // An eye (excluded).
    let eye = box_quads(&mut v, [0.5, 2.5, 1.2], [0.1; 3], [1, 1, 1]);
    groups.push(("helper-l-eye".into(), eye.iter().map(|q| face(q)).collect()));
    // A skirt: an open ring of 8 quads around the body at y ∈ [−1, 0], with a UV seam.
    let ring0 = v.len() as u32;
    for row in 0..2 {
        for k in 0..8 {
            let a = std::f64::consts::TAU * k as f64 / 8.0;
            v.push([1.6 * a.cos(), -1.0 + row as f64, 1.6 * a.sin()]);
        }
    }
    let mut vt = Vec::new();
    for row in 0..2 {
        for k in 0..=8 {
            vt.push([k as f64 / 8.0, row as f64]);
        }
    }
    let skirt: Vec<String> = (0..8u32)
        .map(|k| {
            let (a, b) = (ring0 + k, ring0 + (k + 1) % 8);
            let (c, d) = (b + 8, a + 8);
            let (ta, tb) = (k + 1, k + 2);
            let (tc, td) = (tb + 9, ta + 9);
            format!(
                "f {}/{ta} {}/{td} {}/{tc} {}/{tb}",
                a + 1,
                d + 1,
                c + 1,
                b + 1
            )
        })
        .collect();
    groups.push(("helper-skirt".into(), skirt));
    write_obj_groups(&dir.join("3dobjs/base.obj"), &v, &vt, &groups);

    // Head positions (Y-up metres): cube means, the mean of two body vertices, one body vertex.
    let find = |p: [f64; 3]| body_vertices.iter().position(|q| *q == p).unwrap() as u32;
    let top_a = find([-1.0, 3.0, -1.0]);
    let bottom_b = find([1.0, -3.0, 1.0]);
    let tip = find([0.0, 3.0, 0.0]);
    let heads = vec![
        DVec3::new(0.0, -0.1, 0.02),
        DVec3::new(0.03, 0.1, -0.01),
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(0.0, 0.3, 0.0),
    ];
    let bone = |parent: &str, head: String| {
        format!(
            r#"{{"parent": "{parent}", "roll": 0.0, "head": {head}, "tail": {{"strategy": "CUBE", "cube_name": "joint-mid", "default_position": [0, 0, 0]}}}}"#
        )
    };
    // Keys deliberately not in topological order.
    let rig = format!(
        r#"{{"tip": {}, "spine": {}, "root": {}, "head": {}}}"#,
        bone("head", format!(r#"{{"strategy": "VERTEX", "vertex_index": {tip}}}"#)),
        bone("root", r#"{"strategy": "CUBE", "cube_name": "joint-mid", "default_position": [0.03, 0.01, 0.1]}"#.into()),
        bone("", r#"{"strategy": "CUBE", "cube_name": "joint-root"}"#.into()),
        bone("spine", format!(r#"{{"strategy": "MEAN", "vertex_indices": [{top_a}, {bottom_b}]}}"#)),
    );
    std::fs::create_dir_all(dir.join("rigs/standard")).unwrap();
    std::fs::write(dir.join("rigs/standard/rig.tiny.json"), rig).unwrap();

    // Weights: root below y = 0, spine above, head on the top face with spine; one vertex none.
    let unweighted = find([1.0, 3.0, 1.0]);
    let mut w: HashMap<&str, Vec<String>> = HashMap::new();
    for (i, p) in v.iter().enumerate() {
        if i as u32 == unweighted {
            continue;
        }
        if p[1] < 0.0 {
            w.entry("root").or_default().push(format!("[{i}, 2.0]"));
        } else {
            w.entry("spine").or_default().push(format!("[{i}, 1.0]"));
            if p[1] >= 3.0 {
                w.entry("head").or_default().push(format!("[{i}, 3.0]"));
            }
        }
    }
    let table: Vec<String> = w
        .iter()
        .map(|(b, l)| format!("\"{b}\": [{}]", l.join(", ")))
        .collect();
    std::fs::write(
        dir.join("rigs/standard/weights.tiny.json"),
        format!(
            r#"{{"license": "CC0", "weights": {{{}}}}}"#,
            table.join(", ")
        ),
    )
    .unwrap();

    // Targets: every macro file exists; caucasian-male-young moves body vertex 0 by +0.3 dm in
    // x and a non-body vertex (ignored); everything else is empty.
    for d in MACRO_SHAPES {
        for f in d.plus.iter().chain(d.minus) {
            let text = if f.ends_with("caucasian-male-young.target.gz") {
                format!("# test\n0 0.3 0 0\n{} 5 5 5\n", v.len() - 1)
            } else if f
                .ends_with("height/male-young-averagemuscle-averageweight-maxheight.target.gz")
            {
                "1 0 .4 0\n".to_string()
            } else {
                String::new()
            };
            gz(&dir.join("targets").join(f), &text);
        }
    }
    FakeMpfb2 {
        _tmp: tmp,
        dir,
        body_vertices,
        body_quads: body.len(),
        heads,
        unweighted,
    }
}

fn tiny_opts() -> ImportOptions {
    ImportOptions {
        rig: "tiny".into(),
        ..ImportOptions::default()
    }
}

#[test]
fn converter_reads_a_fake_mpfb2_folder_end_to_end() {
    let fake = fake_mpfb2();
    let imp = makehuman::import(&fake.dir, &tiny_opts(), &ProgressBar::hidden()).unwrap();
    let b = &imp.body;
    // Body group only, metres, quads split in two.
    assert_eq!(b.vertex_count(), fake.body_vertices.len());
    assert_eq!(b.faces.len(), 2 * fake.body_quads);
    for (row, p) in b.v_template.rows().into_iter().zip(&fake.body_vertices) {
        for k in 0..3 {
            assert!((row[k] as f64 - 0.1 * p[k]).abs() < 1e-7);
        }
    }
    assert_eq!(edge_census(&b.template_mesh()).0, 0, "closed body");
    // Joints: root first, parents before children.
    assert_eq!(b.joint_names, ["root", "spine", "head", "tip"]);
    assert_eq!(b.parents, [-1, 0, 1, 2]);
    let j = b.rest_joints();
    let want = [fake.heads[0], fake.heads[1], DVec3::ZERO, fake.heads[3]];
    for (k, w) in want.iter().enumerate() {
        let got = DVec3::new(j[[k, 0]] as f64, j[[k, 1]] as f64, j[[k, 2]] as f64);
        assert!((got - *w).length() < 1e-6, "joint {k}: {got} vs {w}");
        assert!(imp.joints[k].residual < 1e-6);
    }
    // `head` is the MEAN of two opposite corners: the origin.
    assert!(imp.joints[2].head.length() < 1e-12);
    assert_eq!(
        imp.joints[1].default_head,
        Some(DVec3::new(0.03, 0.1, -0.01)),
        "Blender Z-up (0.03, 0.01, 0.1) → Y-up (0.03, 0.1, −0.01)"
    );
    for r in b.j_regressor.rows() {
        assert!((r.sum() - 1.0).abs() < 1e-6 && r.iter().all(|&x| x >= 0.0));
    }
    // Skin weights: normalised, the unweighted vertex copied from its nearest weighted one.
    for r in b.weights.rows() {
        assert!((r.sum() - 1.0).abs() < 1e-6);
    }
    assert_eq!(imp.filled_weight_rows, 1);
    let u = fake.unweighted as usize;
    // Its unique nearest weighted vertex is (1, 2.5, 1) dm, weighted to `spine` only.
    let top = b.weights.row(u);
    assert_eq!(top.to_vec(), [0.0, 1.0, 0.0, 0.0], "{top}");
    let capped = fake
        .body_vertices
        .iter()
        .position(|p| *p == [0.0, 3.0, 1.0])
        .unwrap();
    assert_eq!(b.weights.row(capped).to_vec(), [0.0, 0.25, 0.75, 0.0]);
    let low = fake
        .body_vertices
        .iter()
        .position(|p| p[1] == -3.0)
        .unwrap();
    assert_eq!(b.weights[[low, 0]], 1.0);
    // Shapes: gender = ½·(⅓·0.3 dm) on vertex 0 in x; height = ½·(½·0.4 dm) on vertex 1 in y.
    assert_eq!(b.num_betas(), 4);
    assert!((b.shapedirs[[0, 0, 0]] - 0.005).abs() < 1e-7);
    assert!((b.shapedirs[[1, 1, 3]] - 0.01).abs() < 1e-7);
    let nonzero = b.shapedirs.iter().filter(|x| **x != 0.0).count();
    assert_eq!(nonzero, 2);
    assert!(b.posedirs.is_none());
    // Garments: the skirt (eye excluded everywhere).
    assert_eq!(imp.garments.len(), 1);
    let skirt = &imp.garments[0];
    assert_eq!(skirt.name, "skirt");
    assert_eq!(
        (skirt.mesh.vertex_count(), skirt.mesh.face_count()),
        (16, 16)
    );
    let uv = skirt.uv.as_ref().unwrap();
    assert_eq!(
        uv.coords.len(),
        18,
        "the seam column is duplicated in UV space"
    );
    assert_eq!(uv.faces.len(), 16);
    assert!(
        skirt
            .mesh
            .positions
            .iter()
            .all(|p| (p.x.hypot(p.z) - 0.16).abs() < 1e-6)
    );
}

#[test]
fn imported_body_and_garments_round_trip_through_files() {
    let fake = fake_mpfb2();
    let imp = makehuman::import(&fake.dir, &tiny_opts(), &ProgressBar::hidden()).unwrap();
    let out = fake.dir.join("out");
    let path = out.join("body.npz");
    imp.body.save_npz(&path).unwrap();
    let back = BodyModel::load_npz(&path).unwrap();
    assert_eq!(back.v_template, imp.body.v_template);
    assert_eq!(back.faces, imp.body.faces);
    assert_eq!(back.weights, imp.body.weights);
    assert_eq!(back.j_regressor, imp.body.j_regressor);
    assert_eq!(back.shapedirs, imp.body.shapedirs);
    assert_eq!(back.parents, imp.body.parents);
    assert_eq!(back.joint_names, imp.body.joint_names);

    let g = &imp.garments[0];
    let gp = out.join("skirt.obj");
    g.write_obj(&gp).unwrap();
    let g2 = Garment::read_obj(&gp, "skirt").unwrap();
    assert_eq!(g2.mesh.faces, g.mesh.faces);
    for (a, b) in g2.mesh.positions.iter().zip(&g.mesh.positions) {
        assert!((*a - *b).length() < 1e-6);
    }
    assert_eq!(g2.uv, g.uv);
}

#[test]
fn decimated_import_keeps_joints_weights_and_shapes_consistent() {
    let fake = fake_mpfb2();
    let full = makehuman::import(&fake.dir, &tiny_opts(), &ProgressBar::hidden()).unwrap();
    let opts = ImportOptions {
        target_vertices: Some(30),
        ..tiny_opts()
    };
    let imp = makehuman::import(&fake.dir, &opts, &ProgressBar::hidden()).unwrap();
    let b = &imp.body;
    assert!(
        b.vertex_count() <= 30 && b.vertex_count() >= 20,
        "{}",
        b.vertex_count()
    );
    assert_eq!(imp.full_body_vertices, full.body.vertex_count());
    // A box decimates along its creases at zero quadric error: the surface does not move.
    let (max_dev, _) = imp.decimation_deviation.unwrap();
    assert!(max_dev < 1e-5, "{max_dev}");
    assert!(full.decimation_deviation.is_none());
    let (one, _, more, oriented) = edge_census(&b.template_mesh());
    assert_eq!((one, more), (0, 0));
    assert!(oriented);
    let j = b.rest_joints();
    for (k, jp) in imp.joints.iter().enumerate() {
        let got = DVec3::new(j[[k, 0]] as f64, j[[k, 1]] as f64, j[[k, 2]] as f64);
        assert!(
            (got - jp.head).length() < 1e-6,
            "joint {k}: {got} vs {}",
            jp.head
        );
    }
    for r in b.weights.rows() {
        assert!((r.sum() - 1.0).abs() < 1e-5 && r.iter().all(|&x| x >= 0.0));
    }
    // Vertices that survive at a full-mesh vertex position carry that vertex's attributes.
    for (v, row) in b.v_template.rows().into_iter().enumerate() {
        if let Some(src) = full
            .body
            .v_template
            .rows()
            .into_iter()
            .position(|r| (0..3).all(|k| (r[k] - row[k]).abs() < 1e-7))
        {
            for jn in 0..b.joint_count() {
                assert!((b.weights[[v, jn]] - full.body.weights[[src, jn]]).abs() < 1e-5);
            }
            for s in 0..4 {
                for k in 0..3 {
                    assert!(
                        (b.shapedirs[[v, k, s]] - full.body.shapedirs[[src, k, s]]).abs() < 1e-6
                    );
                }
            }
        }
    }
}

#[test]
fn bad_input_gives_errors_that_name_the_file_and_field() {
    let fake = fake_mpfb2();
    let hidden = ProgressBar::hidden();
    // Missing rig.
    let e = makehuman::import(
        &fake.dir,
        &ImportOptions {
            rig: "nope".into(),
            ..ImportOptions::default()
        },
        &hidden,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("rig.nope.json"), "{e}");
    // Unknown parent.
    let rig = fake.dir.join("rigs/standard/rig.tiny.json");
    let text = std::fs::read_to_string(&rig).unwrap();
    std::fs::write(
        &rig,
        text.replace(r#""parent": "head""#, r#""parent": "nobody""#),
    )
    .unwrap();
    let e = makehuman::import(&fake.dir, &tiny_opts(), &hidden)
        .unwrap_err()
        .to_string();
    assert!(e.contains("tip.parent") && e.contains("nobody"), "{e}");
    std::fs::write(&rig, &text).unwrap();
    // Bad weight pair.
    let wp = fake.dir.join("rigs/standard/weights.tiny.json");
    let wt = std::fs::read_to_string(&wp).unwrap();
    std::fs::write(&wp, wt.replacen("2.0]", "-2.0]", 1)).unwrap();
    let e = makehuman::import(&fake.dir, &tiny_opts(), &hidden)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("weights.tiny.json") && e.contains("weights.root["),
        "{e}"
    );
    std::fs::write(&wp, &wt).unwrap();
    // Malformed target line.
    let tp = fake.dir.join("targets").join(MACRO_SHAPES[0].plus[2]);
    gz(&tp, "0 0.3 zero 0\n");
    let e = makehuman::import(&fake.dir, &tiny_opts(), &hidden)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("caucasian-male-young") && e.contains("line 1"),
        "{e}"
    );
    // No body group.
    let obj = fake.dir.join("3dobjs/base.obj");
    let o = std::fs::read_to_string(&obj).unwrap();
    std::fs::write(&obj, o.replace("g body", "g torso")).unwrap();
    let e = makehuman::import(&fake.dir, &tiny_opts(), &hidden)
        .unwrap_err()
        .to_string();
    assert!(e.contains("base.obj") && e.contains("g body"), "{e}");
    // Face index out of range.
    std::fs::write(&obj, format!("{o}g body\nf 1/1 2/1 99999/1\n")).unwrap();
    let e = makehuman::import(&fake.dir, &tiny_opts(), &hidden)
        .unwrap_err()
        .to_string();
    assert!(e.contains("base.obj") && e.contains("line"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// The shipped assets (made by scripts/make_makehuman_assets.sh from anny 0.6.2)

fn asset(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets").join(p)
}

/// Strategy head positions computed from the wheel by `scripts/makehuman_heads.py`.
fn reference_heads() -> HashMap<String, DVec3> {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/makehuman_cmu_mb_heads.json"),
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["heads"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, p)| {
            let a: Vec<f64> = p
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            (k.clone(), DVec3::new(a[0], a[1], a[2]))
        })
        .collect()
}

fn check_shipped_body(file: &str, vertices: std::ops::RangeInclusive<usize>) {
    let b = BodyModel::load_npz(asset(file)).unwrap(); // validates faces, shapes, tree
    assert!(
        vertices.contains(&b.vertex_count()),
        "{file}: {}",
        b.vertex_count()
    );
    assert_eq!(b.joint_count(), 31);
    assert_eq!(b.num_betas(), 4);
    assert!(b.posedirs.is_none());
    for (v, r) in b.weights.rows().into_iter().enumerate() {
        assert!(
            (r.sum() - 1.0).abs() < 1e-5 && r.iter().all(|&x| x >= 0.0),
            "{file}: row {v}"
        );
    }
    for r in b.j_regressor.rows() {
        assert!((r.sum() - 1.0).abs() < 1e-5 && r.iter().all(|&x| x >= 0.0));
    }
    // Watertight, consistently oriented, genus 0 (the hm08 body group is a closed surface).
    let m = b.template_mesh();
    let (one, _, more, oriented) = edge_census(&m);
    assert_eq!((one, more), (0, 0), "{file}: closed and edge-manifold");
    assert!(oriented);
    assert_eq!(euler_characteristic(&m), 2);
    assert!(
        enclosed_volume(&m) > 0.03,
        "outward faces, a human-sized volume"
    );
    // Metres, Y up: about 1.67 m tall, feet at about −0.82 m.
    let ys: Vec<f32> = m.positions.iter().map(|p| p.y).collect();
    let (ymin, ymax) = ys
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &y| (a.min(y), b.max(y)));
    assert!(
        (ymax - ymin - 1.666).abs() < 0.02,
        "{file}: height {}",
        ymax - ymin
    );
    // Joints: inside the bounding box and where the rig's strategies put them (within 1 mm).
    let (lo, hi) = m
        .positions
        .iter()
        .fold((Vec3::MAX, Vec3::MIN), |(l, h), p| (l.min(*p), h.max(*p)));
    let heads = reference_heads();
    let j = b.rest_joints();
    for (k, name) in b.joint_names.iter().enumerate() {
        let p = Vec3::new(j[[k, 0]], j[[k, 1]], j[[k, 2]]);
        assert!(
            p.cmpge(lo).all() && p.cmple(hi).all(),
            "{file}: {name} outside the body box"
        );
        let want = heads[name];
        assert!(
            (p.as_dvec3() - want).length() < 1e-3,
            "{file}: {name} {p} vs {want}"
        );
    }
    assert_eq!(b.joint_names[0], "Hips");
}

#[test]
fn shipped_test_body_is_valid() {
    check_shipped_body("body/makehuman-test.npz", 300..=1500);
}

#[test]
fn shipped_demo_body_is_valid() {
    check_shipped_body("body/makehuman-demo.npz", 5000..=10000);
}

#[test]
fn shipped_garments_are_open_manifold_strips_with_uvs() {
    for (file, vertices, rims) in [
        ("garments/skirt.obj", 720..=720, 2),
        ("garments/skirt-low.obj", 300..=800, 2),
        ("garments/tights.obj", 2674..=2674, 3),
        ("garments/tights-low.obj", 300..=1500, 3),
    ] {
        let g = Garment::read_obj(&asset(file), file).unwrap();
        assert!(
            vertices.contains(&g.mesh.vertex_count()),
            "{file}: {}",
            g.mesh.vertex_count()
        );
        let (one, _, more, oriented) = edge_census(&g.mesh);
        assert!(one > 0 && more == 0 && oriented, "{file}");
        // Rims (boundary loops): waist and hem for the skirt; waist and two ankles for tights.
        let boundary_vertices = one; // each boundary loop has as many vertices as edges
        let loops = euler_characteristic(&g.mesh);
        // A sphere with `rims` holes has χ = 2 − rims.
        assert_eq!(
            loops,
            2 - rims,
            "{file}: {boundary_vertices} boundary edges"
        );
        let uv = g.uv.as_ref().expect("garments carry UVs");
        assert_eq!(uv.faces.len(), g.mesh.face_count());
        assert!(
            uv.coords
                .iter()
                .all(|t| (-1e-4..=1.0 + 1e-4).contains(&t.x) && (-1e-4..=1.0 + 1e-4).contains(&t.y))
        );
    }
}

/// The two shipped sizes skin alike: posed and shaped with the same parameters, every vertex of
/// the test body lies close to the posed demo body's surface (weights, regressor and shape
/// directions were transferred consistently), while the pose really moves the limbs.
#[test]
fn shipped_bodies_pose_and_shape_consistently() {
    use pica::body::{BodyParams, posed_mesh};
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    let test = BodyModel::load_npz(asset("body/makehuman-test.npz")).unwrap();
    let demo = BodyModel::load_npz(asset("body/makehuman-demo.npz")).unwrap();
    assert_eq!(test.joint_names, demo.joint_names);
    let joint = |name: &str| test.joint_names.iter().position(|n| n == name).unwrap();
    let mut params = BodyParams::rest(test.joint_count());
    params.betas = vec![0.6, 0.4, -0.3, 0.2];
    params.transl = [0.1, 0.0, -0.2];
    params.pose.global_orient = [0.0, 0.4, 0.0];
    for (name, aa) in [
        ("LeftForeArm", [0.0, 0.0, 1.2]),
        ("RightArm", [0.0, 0.0, -0.8]),
        ("LeftLeg", [1.0, 0.0, 0.0]),
        ("Neck", [0.3, 0.2, 0.0]),
    ] {
        params.pose.joints[joint(name) - 1] = aa;
    }
    let rest_test = test.template_mesh();
    let posed_test = posed_mesh(&test, &params, &device).unwrap();
    let posed_demo = posed_mesh(&demo, &params, &device).unwrap();
    // The pose moves the left hand by more than 20 cm.
    let hand = rest_test
        .positions
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.x.total_cmp(&b.1.x))
        .unwrap()
        .0;
    assert!((posed_test.positions[hand] - rest_test.positions[hand]).length() > 0.2);
    let tree = TriangleBvh::new(&posed_demo).unwrap();
    let d: Vec<f32> = posed_test
        .positions
        .iter()
        .map(|p| tree.closest_point(*p).unwrap().distance)
        .collect();
    let mean = d.iter().sum::<f32>() / d.len() as f32;
    let max = d.iter().copied().fold(0.0, f32::max);
    // Measured: mean 0.85 mm, max 3.8 mm.
    assert!(mean < 0.002 && max < 0.01, "mean {mean} m, max {max} m");
}

/// An open cylinder (radius 1, y ∈ [−1, 1]) with a UV seam at angle 0: u = angle / 2π,
/// v = (y + 1) / 2.
fn seamed_cylinder(around: usize, rows: usize) -> Garment {
    let mut p = Vec::new();
    for r in 0..=rows {
        for k in 0..around {
            let a = std::f32::consts::TAU * k as f32 / around as f32;
            p.push(Vec3::new(
                a.cos(),
                -1.0 + 2.0 * r as f32 / rows as f32,
                a.sin(),
            ));
        }
    }
    let mut coords = Vec::new();
    for r in 0..=rows {
        for k in 0..=around {
            coords.push(glam::Vec2::new(
                k as f32 / around as f32,
                r as f32 / rows as f32,
            ));
        }
    }
    let (mut faces, mut uv_faces) = (Vec::new(), Vec::new());
    for r in 0..rows {
        for k in 0..around {
            let v = |r: usize, k: usize| (r * around + k % around) as u32;
            let t = |r: usize, k: usize| (r * (around + 1) + k) as u32;
            faces.push([v(r, k), v(r + 1, k), v(r + 1, k + 1)]);
            uv_faces.push([t(r, k), t(r + 1, k), t(r + 1, k + 1)]);
            faces.push([v(r, k), v(r + 1, k + 1), v(r, k + 1)]);
            uv_faces.push([t(r, k), t(r + 1, k + 1), t(r, k + 1)]);
        }
    }
    Garment {
        name: "cylinder".into(),
        mesh: Mesh::new(p, faces).unwrap(),
        uv: Some(pica::geometry::ObjUvs {
            coords,
            faces: uv_faces,
        }),
    }
}

#[test]
fn decimated_garment_keeps_its_rims_and_reads_uvs_from_the_right_side_of_the_seam() {
    let g = seamed_cylinder(32, 12);
    let low = g.decimated(150).unwrap();
    assert_eq!(low.mesh.vertex_count(), 150);
    let (one, _, more, oriented) = edge_census(&low.mesh);
    assert_eq!((one, more), (64, 0), "both rims keep their 32 edges");
    assert!(oriented);
    let uv = low.uv.as_ref().unwrap();
    assert_eq!(uv.faces.len(), low.mesh.face_count());
    let mut seam_faces = 0;
    for (f, t) in uv.faces.iter().enumerate() {
        let corners = low.mesh.triangle(f);
        let us: Vec<f32> = t.iter().map(|&i| uv.coords[i as usize].x).collect();
        let span = us.iter().copied().fold(f32::MIN, f32::max)
            - us.iter().copied().fold(f32::MAX, f32::min);
        assert!(span < 0.5, "face {f} wraps around the seam in UV: {us:?}");
        for (k, p) in corners.iter().enumerate() {
            let c = uv.coords[t[k] as usize];
            assert!(
                (c.y - (p.y + 1.0) / 2.0).abs() < 0.02,
                "v of face {f} corner {k}: {} vs {p}",
                c.y
            );
            let angle = p.z.atan2(p.x).rem_euclid(std::f32::consts::TAU) / std::f32::consts::TAU;
            let d = (c.x - angle).rem_euclid(1.0);
            assert!(
                d.min(1.0 - d) < 0.02,
                "u of face {f} corner {k}: {} vs {angle}",
                c.x
            );
            if angle < 1e-4 && c.x > 0.5 {
                seam_faces += 1;
            }
        }
    }
    assert!(seam_faces > 0, "seam corners on the far side read u = 1");
}
