//! 3DGS PLY io, spherical harmonics, ActorsHQ calibration.csv and `pica render`.

// Index loops over channels and coefficients read closer to the equations here.
#![allow(clippy::needless_range_loop)]

use glam::{DMat3, DVec3, Quat, Vec3};
use pica::capture::calibration::{CalibrationRow, rotation_matrix, rotation_vector};
use pica::capture::{Calibration, Camera};
use pica::export::gaussian_ply::{canonical_properties, parse_gaussian_ply};
use pica::export::{GaussianCloud, read_gaussian_ply, write_gaussian_ply};
use pica::splat::sh::{MAX_SH_COEFFS, SH_C0, ShDegree, dc_to_rgb, sh_basis, sh_to_rgb};
use std::path::{Path, PathBuf};

/// A fresh directory for one test's files.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("render-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A small deterministic generator (SplitMix64) so tests need no extra crates.
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn unit_vector(&mut self) -> DVec3 {
        loop {
            let v = DVec3::new(
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
            );
            let l = v.length();
            if l > 0.1 && l < 1.0 {
                return v / l;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Spherical harmonics
// ---------------------------------------------------------------------------------------------

/// Associated Legendre `P_l^m(x)`, m ≥ 0, with the Condon–Shortley phase, by the standard
/// three-term recurrence (independent of the Cartesian polynomials under test).
fn legendre(l: i32, m: i32, x: f64) -> f64 {
    let mut pmm = 1.0;
    let s = (1.0 - x * x).max(0.0).sqrt();
    for i in 1..=m {
        pmm *= -((2 * i - 1) as f64) * s;
    }
    if l == m {
        return pmm;
    }
    let mut pm1 = x * (2 * m + 1) as f64 * pmm;
    if l == m + 1 {
        return pm1;
    }
    let mut pl = 0.0;
    for ll in m + 2..=l {
        pl = ((2 * ll - 1) as f64 * x * pm1 - (ll + m - 1) as f64 * pmm) / (ll - m) as f64;
        pmm = pm1;
        pm1 = pl;
    }
    pl
}

fn factorial(n: i32) -> f64 {
    (1..=n).map(f64::from).product()
}

/// Real SH from spherical coordinates: `√2 K P_l^|m| sin(|m|φ)` (m<0), `K P_l^0` (m=0),
/// `√2 K P_l^m cos(mφ)` (m>0), `K = √((2l+1)/(4π)·(l−|m|)!/(l+|m|)!)`.
fn real_sh(l: i32, m: i32, d: DVec3) -> f64 {
    let theta = d.z.clamp(-1.0, 1.0).acos();
    let phi = d.y.atan2(d.x);
    let am = m.abs();
    let k = ((2 * l + 1) as f64 / (4.0 * std::f64::consts::PI) * factorial(l - am)
        / factorial(l + am))
    .sqrt();
    let p = legendre(l, am, theta.cos());
    match m.signum() {
        -1 => std::f64::consts::SQRT_2 * k * p * (am as f64 * phi).sin(),
        0 => k * p,
        _ => std::f64::consts::SQRT_2 * k * p * (am as f64 * phi).cos(),
    }
}

#[test]
fn sh_basis_matches_closed_form_real_sh_with_condon_shortley_phase() {
    let mut rng = Rng(1);
    for _ in 0..200 {
        let d = rng.unit_vector();
        let b = sh_basis(ShDegree::D3, d.as_vec3());
        let mut idx = 0;
        for l in 0..=3 {
            for m in -l..=l {
                let want = real_sh(l, m, d);
                assert!(
                    (b[idx] as f64 - want).abs() < 2e-6,
                    "Y_{l},{m}({d}): got {}, closed form {want}",
                    b[idx]
                );
                idx += 1;
            }
        }
    }
}

#[test]
fn sh_basis_of_lower_degree_is_the_prefix_and_ignores_direction_length() {
    let mut rng = Rng(2);
    for _ in 0..20 {
        let d = rng.unit_vector().as_vec3();
        let full = sh_basis(ShDegree::D3, d);
        for degree in ShDegree::ALL {
            let b = sh_basis(degree, d * 7.5);
            let n = degree.num_coeffs();
            for k in 0..MAX_SH_COEFFS {
                let want = if k < n { full[k] } else { 0.0 };
                assert!((b[k] - want).abs() < 1e-6, "degree {degree:?} k {k}");
            }
        }
    }
    // Zero direction: DC only, no NaN.
    let b = sh_basis(ShDegree::D3, Vec3::ZERO);
    assert_eq!(b[0], SH_C0);
    assert!(b[1..].iter().all(|&v| v == 0.0));
}

/// Addition theorem: `Σ_m Y_lm(a) Y_lm(b) = (2l+1)/(4π) P_l(a·b)`; it depends only on the angle
/// between a and b, so it holds for every rotation of the pair.
#[test]
fn sh_bands_satisfy_the_addition_theorem() {
    let mut rng = Rng(3);
    for _ in 0..100 {
        let a = rng.unit_vector();
        let b = rng.unit_vector();
        let ya = sh_basis(ShDegree::D3, a.as_vec3());
        let yb = sh_basis(ShDegree::D3, b.as_vec3());
        let mut start = 0;
        for l in 0..=3usize {
            let n = 2 * l + 1;
            let dot: f64 = (start..start + n)
                .map(|k| ya[k] as f64 * yb[k] as f64)
                .sum();
            let want =
                (2 * l + 1) as f64 / (4.0 * std::f64::consts::PI) * legendre(l as i32, 0, a.dot(b));
            assert!((dot - want).abs() < 1e-5, "band {l}: {dot} vs {want}");
            start += n;
        }
    }
}

#[test]
fn sh_basis_has_parity_minus_one_to_the_l() {
    let mut rng = Rng(4);
    for _ in 0..50 {
        let d = rng.unit_vector().as_vec3();
        let (p, q) = (sh_basis(ShDegree::D3, d), sh_basis(ShDegree::D3, -d));
        let mut k = 0;
        for l in 0..=3 {
            for _ in 0..2 * l + 1 {
                let sign = if l % 2 == 0 { 1.0 } else { -1.0 };
                assert!((q[k] - sign * p[k]).abs() < 1e-6);
                k += 1;
            }
        }
    }
}

#[test]
fn sh_colour_is_offset_sum_clamped_at_zero() {
    let dc = [1.0f32, -0.5, -3.0];
    let rgb = sh_to_rgb(ShDegree::D0, &[dc], Vec3::X);
    let want = dc_to_rgb(dc);
    assert!((rgb[0] - want[0]).abs() < 1e-7 && (rgb[1] - want[1]).abs() < 1e-7);
    assert!((rgb[0] - (0.5 + 0.282_094_79)).abs() < 1e-6);
    assert_eq!(rgb[2], 0.0, "0.5 + C0·(−3) < 0 must clamp to 0");

    // Degree 1, red channel: 0.5 + C1·(−y·c1 + z·c2 − x·c3) seen along +z with c2 = 1.
    let mut coeffs = [[0.0f32; 3]; 4];
    coeffs[2] = [1.0, 0.0, 0.0];
    let front = sh_to_rgb(ShDegree::D1, &coeffs, Vec3::Z);
    let back = sh_to_rgb(ShDegree::D1, &coeffs, -Vec3::Z);
    let c1 = (3.0 / (4.0 * std::f32::consts::PI)).sqrt();
    assert!((front[0] - (0.5 + c1)).abs() < 1e-6);
    assert!((back[0] - (0.5 - c1)).abs() < 1e-6);
    assert_eq!(front[1], 0.5);
}

#[test]
fn sh_degree_from_rest_count() {
    assert_eq!(ShDegree::from_rest_count(0), Some(ShDegree::D0));
    assert_eq!(ShDegree::from_rest_count(9), Some(ShDegree::D1));
    assert_eq!(ShDegree::from_rest_count(24), Some(ShDegree::D2));
    assert_eq!(ShDegree::from_rest_count(45), Some(ShDegree::D3));
    assert_eq!(ShDegree::from_rest_count(10), None);
    assert!(ShDegree::new(4).is_err());
}

// ---------------------------------------------------------------------------------------------
// 3DGS PLY
// ---------------------------------------------------------------------------------------------

fn random_cloud(rng: &mut Rng, n: usize, degree: ShDegree) -> GaussianCloud {
    let mut r = |lo, hi| rng.uniform(lo, hi) as f32;
    let k = degree.num_coeffs();
    GaussianCloud::new(
        (0..n)
            .map(|_| [r(-2.0, 2.0), r(-2.0, 2.0), r(-2.0, 2.0)])
            .collect(),
        (0..n)
            .map(|_| [r(-6.0, 0.0), r(-6.0, 0.0), r(-6.0, 0.0)])
            .collect(),
        (0..n)
            .map(|_| [r(-1.0, 1.0), r(-1.0, 1.0), r(-1.0, 1.0), r(-1.0, 1.0)])
            .collect(),
        (0..n).map(|_| r(-4.0, 4.0)).collect(),
        degree,
        (0..n * k * 3).map(|_| r(-1.0, 1.0)).collect(),
    )
    .unwrap()
}

#[test]
fn ply_round_trip_is_exact_for_every_degree() {
    let dir = scratch("ply_round_trip");
    let mut rng = Rng(10);
    for degree in ShDegree::ALL {
        let cloud = random_cloud(&mut rng, 37, degree);
        let path = dir.join(format!("cloud{}.ply", degree.value()));
        write_gaussian_ply(&path, &cloud).unwrap();
        let back = read_gaussian_ply(&path).unwrap();
        assert_eq!(back, cloud, "degree {degree:?}");
        // 4 bytes per canonical property per Gaussian after the header.
        let bytes = std::fs::read(&path).unwrap();
        let body = bytes.len() - header_len(&bytes);
        assert_eq!(body, 37 * 4 * (17 + degree.num_rest_values()));
    }
}

fn header_len(bytes: &[u8]) -> usize {
    let marker = b"end_header\n";
    bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .unwrap()
        + marker.len()
}

#[test]
fn ply_writer_uses_the_canonical_3dgs_header() {
    let dir = scratch("ply_header");
    let cloud = random_cloud(&mut Rng(11), 2, ShDegree::D3);
    let path = dir.join("c.ply");
    write_gaussian_ply(&path, &cloud).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let header = std::str::from_utf8(&bytes[..header_len(&bytes)]).unwrap();
    let mut want = String::from("ply\nformat binary_little_endian 1.0\nelement vertex 2\n");
    for p in [
        "x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2",
    ] {
        want += &format!("property float {p}\n");
    }
    for j in 0..45 {
        want += &format!("property float f_rest_{j}\n");
    }
    for p in [
        "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3",
    ] {
        want += &format!("property float {p}\n");
    }
    want += "end_header\n";
    assert_eq!(header, want);
    assert_eq!(canonical_properties(ShDegree::D3).len(), 62);
}

/// Known values for a hand-written PLY: Gaussian `i` has mean (i, 2i, −i), f_dc_c = 0.1·c + i,
/// f_rest_j = 100·(i+1) + j, opacity logit 0 (→ 0.5), log-scales ln(0.1·(c+1)), rot (1,0,0,0)·(i+1).
fn known_value(i: usize, name: &str) -> f64 {
    let fi = i as f64;
    match name {
        "x" => fi,
        "y" => 2.0 * fi,
        "z" => -fi,
        "opacity" => 0.0,
        "rot_0" => fi + 1.0,
        "rot_1" | "rot_2" | "rot_3" => 0.0,
        "red" => 200.0,
        "junk" => -7.0,
        _ => {
            if let Some(c) = name.strip_prefix("f_dc_") {
                0.1 * c.parse::<f64>().unwrap() + fi
            } else if let Some(j) = name.strip_prefix("f_rest_") {
                100.0 * (fi + 1.0) + j.parse::<f64>().unwrap()
            } else if let Some(c) = name.strip_prefix("scale_") {
                (0.1 * (c.parse::<f64>().unwrap() + 1.0)).ln()
            } else {
                panic!("no known value for {name}")
            }
        }
    }
}

/// Vertex properties in a scrambled order with extras, as (type, name).
fn scrambled_properties(rest: usize) -> Vec<(&'static str, String)> {
    let mut props: Vec<(&str, String)> = vec![
        ("float", "rot_3".into()),
        ("double", "x".into()),
        ("uchar", "red".into()),
        ("float", "opacity".into()),
    ];
    // f_rest in reverse order, interleaved with the rest.
    for j in (0..rest).rev() {
        props.push(("float", format!("f_rest_{j}")));
    }
    for p in [
        "scale_2", "f_dc_1", "y", "rot_0", "scale_0", "f_dc_0", "z", "rot_2",
    ] {
        props.push(("float", p.into()));
    }
    props.push(("double", "junk".into()));
    for p in ["scale_1", "f_dc_2", "rot_1"] {
        props.push(("float", p.into()));
    }
    props
}

fn check_known_cloud(cloud: &GaussianCloud, n: usize, degree: ShDegree) {
    assert_eq!(cloud.len(), n);
    assert_eq!(cloud.sh_degree(), degree);
    let k = degree.num_coeffs();
    let scales = cloud.scales();
    let opacities = cloud.opacities();
    let rots = cloud.unit_rotations();
    for i in 0..n {
        let fi = i as f32;
        assert_eq!(cloud.means()[i], [fi, 2.0 * fi, -fi]);
        for c in 0..3 {
            assert!((scales[i][c] - 0.1 * (c as f32 + 1.0)).abs() < 1e-6);
        }
        assert_eq!(opacities[i], 0.5);
        assert_eq!(cloud.rotations()[i], [fi + 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(rots[i], [1.0, 0.0, 0.0, 0.0]);
        let coeffs = cloud.sh_of(i);
        for c in 0..3 {
            assert!((coeffs[0][c] - (0.1 * c as f32 + fi)).abs() < 1e-6);
            // Channel-major f_rest: f_rest_{c(K−1) + k−1} is coefficient k of channel c.
            for kk in 1..k {
                let j = c * (k - 1) + kk - 1;
                assert_eq!(
                    coeffs[kk][c],
                    100.0 * (fi + 1.0) + j as f32,
                    "i {i} c {c} k {kk}"
                );
            }
        }
    }
}

/// Builds a binary PLY: a `camera` element before the vertices, scrambled vertex properties,
/// and a `face` list element after them.
fn hand_written_binary_ply(n: usize, rest: usize, little: bool) -> Vec<u8> {
    let props = scrambled_properties(rest);
    let mut out = format!(
        "ply\nformat {} 1.0\ncomment made by hand\nelement camera 1\nproperty float view_px\n\
         property list uchar int tags\nelement vertex {n}\n",
        if little {
            "binary_little_endian"
        } else {
            "binary_big_endian"
        }
    )
    .into_bytes();
    for (ty, name) in &props {
        out.extend(format!("property {ty} {name}\n").bytes());
    }
    out.extend(b"element face 1\nproperty list uchar int vertex_indices\nend_header\n");
    let f32b = |v: f32| {
        if little {
            v.to_le_bytes()
        } else {
            v.to_be_bytes()
        }
    };
    let f64b = |v: f64| {
        if little {
            v.to_le_bytes()
        } else {
            v.to_be_bytes()
        }
    };
    let i32b = |v: i32| {
        if little {
            v.to_le_bytes()
        } else {
            v.to_be_bytes()
        }
    };
    // camera element: one float, a 2-item int list.
    out.extend(f32b(9.0));
    out.push(2);
    out.extend(i32b(5));
    out.extend(i32b(6));
    for i in 0..n {
        for (ty, name) in &props {
            let v = known_value(i, name);
            match *ty {
                "float" => out.extend(f32b(v as f32)),
                "double" => out.extend(f64b(v)),
                "uchar" => out.push(v as u8),
                _ => unreachable!(),
            }
        }
    }
    out.push(3);
    for v in [0, 1, 2] {
        out.extend(i32b(v));
    }
    out
}

#[test]
fn ply_reads_hand_written_binary_with_any_property_order() {
    for (rest, degree) in [(45, ShDegree::D3), (9, ShDegree::D1), (0, ShDegree::D0)] {
        for little in [true, false] {
            let bytes = hand_written_binary_ply(3, rest, little);
            let cloud = parse_gaussian_ply(Path::new("hand.ply"), &bytes).unwrap();
            check_known_cloud(&cloud, 3, degree);
        }
    }
}

#[test]
fn ply_reads_ascii() {
    let n = 2;
    let props = scrambled_properties(24);
    let mut text = format!("ply\r\nformat ascii 1.0\r\nelement vertex {n}\r\n");
    for (ty, name) in &props {
        text += &format!("property {ty} {name}\r\n");
    }
    text += "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
    for i in 0..n {
        let vals: Vec<String> = props
            .iter()
            .map(|(_, name)| format!("{}", known_value(i, name)))
            .collect();
        text += &vals.join(" ");
        text += "\n";
    }
    text += "3 0 1 2\n";
    let cloud = parse_gaussian_ply(Path::new("ascii.ply"), text.as_bytes()).unwrap();
    check_known_cloud(&cloud, n, ShDegree::D2);
}

fn ply_error(bytes: &[u8]) -> String {
    parse_gaussian_ply(Path::new("bad.ply"), bytes)
        .expect_err("expected an error")
        .to_string()
}

#[test]
fn ply_errors_name_the_file_and_the_property() {
    let good = hand_written_binary_ply(2, 45, true);
    // A missing required property.
    let text = String::from_utf8_lossy(&good[..header_len(&good)]).to_string();
    let without_rot2 = text.replace("property float rot_2\n", "");
    let mut bytes = without_rot2.into_bytes();
    bytes.extend(&good[header_len(&good)..]);
    let e = ply_error(&bytes);
    assert!(e.contains("bad.ply") && e.contains("property rot_2"), "{e}");

    // A number of f_rest values no SH degree has.
    let odd = text.replace("property float f_rest_44\n", "");
    let e = ply_error(odd.as_bytes());
    assert!(e.contains("f_rest") && e.contains("44"), "{e}");

    // A gap in f_rest numbering (f_rest_44 renamed to f_rest_45).
    let gap = text.replace("property float f_rest_44\n", "property float f_rest_45\n");
    let e = ply_error(gap.as_bytes());
    assert!(e.contains("f_rest_45"), "{e}");

    // Truncated body.
    let e = ply_error(&good[..good.len() - 40]);
    assert!(
        e.contains("2 vertices") && e.contains("bytes follow the header"),
        "{e}"
    );

    // A vertex count the file cannot hold is refused before any allocation.
    let huge = text.replace("element vertex 2\n", "element vertex 4000000000000\n");
    let mut bytes = huge.into_bytes();
    bytes.extend(&good[header_len(&good)..]);
    let e = ply_error(&bytes);
    assert!(e.contains("4000000000000 vertices"), "{e}");

    // Not a PLY, no vertices, unknown format, header never ends.
    assert!(ply_error(b"hello").contains("magic"));
    let e = ply_error(b"ply\nformat ascii 1.0\nelement face 0\nend_header\n");
    assert!(e.contains("element vertex"), "{e}");
    let e = ply_error(b"ply\nformat binary_middle_endian 1.0\nend_header\n");
    assert!(e.contains("header line 2"), "{e}");
    assert!(ply_error(b"ply\nformat ascii 1.0\nelement vertex 1\n").contains("end_header"));
    let e =
        ply_error(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n");
    assert!(e.contains("property y"), "{e}");

    // Non-numeric ASCII value.
    let mut text = String::from("ply\nformat ascii 1.0\nelement vertex 1\n");
    for p in canonical_properties(ShDegree::D0) {
        text += &format!("property float {p}\n");
    }
    text += "end_header\n0 0 zero 0 0 0 0 0 0 0 0 0 0 1 0 0 0\n";
    let e = ply_error(text.as_bytes());
    assert!(
        e.contains("vertex 0 property z") && e.contains("zero"),
        "{e}"
    );

    // A compressed (chunked) PLY is named as such.
    let e = ply_error(
        b"ply\nformat binary_little_endian 1.0\nelement chunk 0\nproperty float min_x\n\
          element vertex 0\nproperty uint packed_position\nproperty uint packed_rotation\nend_header\n",
    );
    assert!(e.contains("compressed"), "{e}");

    // Missing file.
    let e = read_gaussian_ply("/nonexistent/dir/x.ply")
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/dir/x.ply"), "{e}");
}

#[test]
fn baked_colour_export_round_trips_through_ply() {
    let dir = scratch("baked");
    let means = [Vec3::new(0.1, 0.2, 0.3), Vec3::new(-1.0, 0.5, 2.0)];
    let scales = [Vec3::new(0.01, 0.02, 0.03), Vec3::splat(0.5)];
    let rotations = [Quat::IDENTITY, Quat::from_rotation_y(0.7)];
    let opacities = [0.25, 0.9];
    let colors = [[0.2, 0.4, 0.6], [1.0, 0.0, 0.5]];
    let cloud =
        GaussianCloud::from_baked_colors(&means, &scales, &rotations, &opacities, &colors).unwrap();
    assert_eq!(cloud.sh_degree(), ShDegree::D3);
    let path = dir.join("frame.ply");
    write_gaussian_ply(&path, &cloud).unwrap();
    let back = read_gaussian_ply(&path).unwrap();
    assert_eq!(back, cloud);
    for i in 0..2 {
        assert!(
            back.sh_of(i)[1..].iter().all(|c| *c == [0.0; 3]),
            "45 zero f_rest"
        );
        let s = back.scales()[i];
        for c in 0..3 {
            assert!((s[c] - scales[i][c]).abs() < 1e-6);
        }
        assert!((back.opacities()[i] - opacities[i]).abs() < 1e-6);
        let q = back.unit_rotations()[i];
        let want = rotations[i];
        assert!((Quat::from_xyzw(q[1], q[2], q[3], q[0]).dot(want) - 1.0).abs() < 1e-6);
    }
    // DC-only colour is view independent and equals the baked colour.
    for eye in [Vec3::new(0.0, 0.0, -5.0), Vec3::new(3.0, 1.0, 2.0)] {
        let rgb = back.colors_from(eye);
        for i in 0..2 {
            for c in 0..3 {
                assert!((rgb[i][c] - colors[i][c]).abs() < 1e-6, "{rgb:?}");
            }
        }
    }
    // The same export from tensors (the splat op's layout) gives the same cloud.
    let device = pica::backend::device(pica::config::BackendKind::Ndarray).unwrap();
    let t2 = |v: Vec<f32>, w: usize| {
        burn::tensor::Tensor::<2>::from_data(
            burn::tensor::TensorData::new(v.clone(), [v.len() / w, w]),
            &device,
        )
    };
    let from_tensors = GaussianCloud::from_baked_tensors(
        t2(means.iter().flat_map(|m| m.to_array()).collect(), 3),
        t2(scales.iter().flat_map(|m| m.to_array()).collect(), 3),
        t2(
            rotations
                .iter()
                .flat_map(|q| [q.w, q.x, q.y, q.z])
                .collect(),
            4,
        ),
        burn::tensor::Tensor::<1>::from_data(
            burn::tensor::TensorData::new(opacities.to_vec(), [2]),
            &device,
        ),
        t2(colors.iter().flatten().copied().collect(), 3),
    )
    .unwrap();
    assert_eq!(from_tensors, cloud);
    assert!(
        GaussianCloud::from_baked_tensors(
            t2(vec![0.0; 6], 3),
            t2(vec![0.1; 6], 3),
            t2(vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0], 3),
            burn::tensor::Tensor::<1>::from_data(
                burn::tensor::TensorData::new(vec![0.5f32; 2], [2]),
                &device
            ),
            t2(vec![0.5; 6], 3),
        )
        .is_err(),
        "quaternions [N,3] rejected"
    );

    // Bad inputs are rejected.
    assert!(
        GaussianCloud::from_baked_colors(&means, &scales, &rotations, &[0.5, 1.0], &colors)
            .is_err()
    );
    assert!(
        GaussianCloud::from_baked_colors(
            &means,
            &[Vec3::ZERO, Vec3::ONE],
            &rotations,
            &opacities,
            &colors
        )
        .is_err()
    );
    assert!(
        GaussianCloud::from_baked_colors(&means[..1], &scales, &rotations, &opacities, &colors)
            .is_err()
    );
}

// ---------------------------------------------------------------------------------------------
// calibration.csv
// ---------------------------------------------------------------------------------------------

/// The example row of the ActorsHQ README.
const README_CSV: &str = "name,w,h,rx,ry,rz,tx,ty,tz,fx,fy,px,py\n\
Cam001, 4112, 3008, 3.14159265359, 0.0, 0.0, 1.0, 0.0, 230.0, 1.773863, 1.773863, 0.5, 0.5\n";

/// Rodrigues' formula `R = I + sin θ K + (1 − cos θ) K²` written out here, independent of the
/// library's quaternion route.
fn rodrigues(v: DVec3) -> DMat3 {
    let theta = v.length();
    let k = v / theta;
    let kx = DMat3::from_cols(
        DVec3::new(0.0, k.z, -k.y),
        DVec3::new(-k.z, 0.0, k.x),
        DVec3::new(k.y, -k.x, 0.0),
    );
    DMat3::IDENTITY + kx * theta.sin() + kx * kx * (1.0 - theta.cos())
}

#[test]
fn calibration_readme_row_projects_the_origin_to_the_expected_pixel() {
    let cal = Calibration::parse(Path::new("calibration.csv"), README_CSV).unwrap();
    assert_eq!(cal.names().collect::<Vec<_>>(), ["Cam001"]);
    let cam = cal.camera("Cam001", 1).unwrap();
    assert_eq!((cam.width, cam.height), (4112, 3008));
    // R_cw = rotation by π about x = diag(1, −1, −1); the camera at (1, 0, 230) looks down −z.
    // The world origin is at x_cam = R_cwᵀ(0 − c) = (−1, 0, 230).
    let f = 1.773863 * 4112.0;
    let (u, v) = (2056.0 - f / 230.0, 1504.0);
    let p = cam
        .project(Vec3::ZERO)
        .expect("origin is in front of the camera");
    assert!(
        (p.x as f64 - u).abs() < 1e-3 && (p.y as f64 - v).abs() < 1e-3,
        "{p}"
    );
    assert!((cam.fy as f64 - 1.773863 * 3008.0).abs() < 1e-2);
    assert!((cam.center() - Vec3::new(1.0, 0.0, 230.0)).length() < 1e-4);
    // At 4x (the 4x folder's 1028×752) the same row gives the same view, a quarter the size.
    // Windows line ends and a byte-order mark are accepted.
    let windows = format!("\u{feff}{}", README_CSV.replace('\n', "\r\n"));
    assert_eq!(
        Calibration::parse(Path::new("w.csv"), &windows).unwrap(),
        cal
    );
    let all = cal.cameras(1).unwrap();
    assert_eq!(all.len(), 1);
    assert_eq!(all[0], ("Cam001", cam));
    let small = cal.camera("Cam001", 4).unwrap();
    assert_eq!((small.width, small.height), (1028, 752));
    let q = small.project(Vec3::ZERO).unwrap();
    assert!((q.x as f64 - u / 4.0).abs() < 1e-3 && (q.y as f64 - v / 4.0).abs() < 1e-3);
}

#[test]
fn calibration_camera_projects_points_given_in_camera_coordinates() {
    let mut rng = Rng(20);
    for _ in 0..20 {
        let r = rng.unit_vector() * rng.uniform(0.01, 3.1);
        let c = DVec3::new(
            rng.uniform(-3.0, 3.0),
            rng.uniform(-3.0, 3.0),
            rng.uniform(-3.0, 3.0),
        );
        let row = CalibrationRow {
            name: "CamX".into(),
            width: 640,
            height: 480,
            rotation_c2w: r,
            center: c,
            fx: rng.uniform(0.8, 1.5),
            fy: rng.uniform(0.8, 1.5),
            px: rng.uniform(0.4, 0.6),
            py: rng.uniform(0.4, 0.6),
        };
        let cam = row.camera().unwrap();
        // X_world = R_cw X_cam + c, so this point sits at X_cam in the camera frame.
        let x_cam = DVec3::new(
            rng.uniform(-0.5, 0.5),
            rng.uniform(-0.5, 0.5),
            rng.uniform(1.0, 4.0),
        );
        let x_world = rodrigues(r) * x_cam + c;
        let p = cam.project(x_world.as_vec3()).unwrap();
        let u = row.fx * 640.0 * x_cam.x / x_cam.z + row.px * 640.0;
        let v = row.fy * 480.0 * x_cam.y / x_cam.z + row.py * 480.0;
        assert!(
            (p.x as f64 - u).abs() < 2e-3 && (p.y as f64 - v).abs() < 2e-3,
            "{p} vs ({u}, {v})"
        );
    }
}

#[test]
fn calibration_csv_round_trips() {
    let dir = scratch("calibration_round_trip");
    let mut rng = Rng(21);
    let rows: Vec<CalibrationRow> = (0..5)
        .map(|i| CalibrationRow {
            name: format!("Cam{:03}", i + 1),
            width: if i % 2 == 0 { 4112 } else { 3008 },
            height: if i % 2 == 0 { 3008 } else { 4112 },
            rotation_c2w: rng.unit_vector() * rng.uniform(0.0, 3.1),
            center: DVec3::new(
                rng.uniform(-5.0, 5.0),
                rng.uniform(0.0, 2.0),
                rng.uniform(-5.0, 5.0),
            ),
            fx: rng.uniform(1.0, 2.0),
            fy: rng.uniform(1.0, 2.0),
            px: rng.uniform(0.45, 0.55),
            py: rng.uniform(0.45, 0.55),
        })
        .collect();
    let cal = Calibration::new(rows).unwrap();
    let path = dir.join("calibration.csv");
    cal.write(&path).unwrap();
    let back = Calibration::read(&path).unwrap();
    assert_eq!(back.len(), 5);
    for (a, b) in cal.rows().iter().zip(back.rows()) {
        assert_eq!(a.name, b.name);
        assert_eq!((a.width, a.height), (b.width, b.height));
        for (x, y) in [
            (a.rotation_c2w, b.rotation_c2w),
            (a.center, b.center),
            (DVec3::new(a.fx, a.fy, a.px), DVec3::new(b.fx, b.fy, b.px)),
        ] {
            assert!((x - y).abs().max_element() < 1e-6, "{x} vs {y}");
        }
        assert!((a.py - b.py).abs() < 1e-6);
    }
    // The README row survives a write/read as well.
    let readme = Calibration::parse(Path::new("r.csv"), README_CSV).unwrap();
    let again = Calibration::parse(Path::new("r2.csv"), &readme.to_csv()).unwrap();
    assert_eq!(readme, again);
}

#[test]
fn camera_to_calibration_row_and_back_is_the_same_camera() {
    let mut rng = Rng(22);
    for i in 0..30 {
        let eye = Vec3::new(
            rng.uniform(-4.0, 4.0) as f32,
            rng.uniform(-1.0, 3.0) as f32,
            rng.uniform(-4.0, 4.0) as f32,
        );
        let target = Vec3::new(0.0, 1.0, 0.0);
        let cam = Camera::look_at(eye, target, Vec3::Y, 0.4 + 0.03 * i as f32, 320, 240).unwrap();
        let row = CalibrationRow::from_camera("C", &cam);
        let back = row.camera().unwrap();
        let dr = (back.rotation - cam.rotation).to_cols_array();
        assert!(dr.iter().all(|v| v.abs() < 1e-5), "rotation");
        assert!((back.translation - cam.translation).length() < 1e-4);
        for (a, b) in [
            (back.fx, cam.fx),
            (back.fy, cam.fy),
            (back.cx, cam.cx),
            (back.cy, cam.cy),
        ] {
            assert!((a - b).abs() < 1e-3 * b.abs().max(1.0), "{a} vs {b}");
        }
        assert!((row.center.as_vec3() - eye).length() < 1e-4);
    }
}

#[test]
fn rotation_vector_inverts_rodrigues_including_small_and_half_turn_angles() {
    let mut rng = Rng(23);
    let mut cases: Vec<DVec3> = (0..50)
        .map(|_| rng.unit_vector() * rng.uniform(0.0, std::f64::consts::PI))
        .collect();
    cases.push(DVec3::new(1e-9, -2e-9, 3e-9));
    cases.push(DVec3::ZERO);
    cases.push(DVec3::new(std::f64::consts::PI - 1e-7, 0.0, 0.0));
    cases.push(DVec3::new(0.0, 0.0, std::f64::consts::PI));
    for v in cases {
        let r = rotation_matrix(v);
        if v.length() > 1e-6 {
            let want = rodrigues(v);
            assert!(
                (r.to_cols_array().iter().zip(want.to_cols_array()))
                    .all(|(a, b)| (a - b).abs() < 1e-12)
            );
        }
        let back = rotation_vector(r);
        // At exactly π, v and −v are the same rotation.
        let r2 = rotation_matrix(back);
        let d = r2
            .to_cols_array()
            .iter()
            .zip(r.to_cols_array())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(d < 1e-9, "{v} -> {back}");
        if v.length() < std::f64::consts::PI - 1e-3 {
            assert!((back - v).length() < 1e-9, "{v} -> {back}");
        }
    }
}

fn calibration_error(text: &str) -> String {
    Calibration::parse(Path::new("/data/calibration.csv"), text)
        .expect_err("expected an error")
        .to_string()
}

#[test]
fn calibration_errors_name_file_line_and_column() {
    let header = "name,w,h,rx,ry,rz,tx,ty,tz,fx,fy,px,py\n";
    let e = calibration_error("Cam001,4112,3008,0,0,0,0,0,0,1,1,0.5,0.5\n");
    assert!(
        e.contains("/data/calibration.csv") && e.contains("header") && e.contains("line 1"),
        "{e}"
    );
    let e = calibration_error("");
    assert!(e.contains("header") && e.contains("empty"), "{e}");
    let e = calibration_error(&format!(
        "{header}Cam001,4112,3008,0,0,0,0,0,0,1,1,0.5,0.5\nCam002,4112,3008,0,0,0\n"
    ));
    assert!(
        e.contains("line 3") && e.contains("13") && e.contains("got 6"),
        "{e}"
    );
    let e = calibration_error(&format!(
        "{header}Cam001,4112,3008,0,0,0,0,0,0,abc,1,0.5,0.5\n"
    ));
    assert!(
        e.contains("line 2, column 10 (fx)") && e.contains("`abc`"),
        "{e}"
    );
    let e = calibration_error(&format!("{header}Cam001,-4,3008,0,0,0,0,0,0,1,1,0.5,0.5\n"));
    assert!(e.contains("column 2 (w)"), "{e}");
    let e = calibration_error(&format!(
        "{header}Cam001,4,3008,0,nan,0,0,0,0,1,1,0.5,0.5\n"
    ));
    assert!(e.contains("column 5 (ry)"), "{e}");
    let e = calibration_error(&format!("{header}Cam001,4,3008,0,0,0,0,0,0,0,1,0.5,0.5\n"));
    assert!(e.contains("column 10 (fx)") && e.contains("> 0"), "{e}");
    let e = calibration_error(header);
    assert!(e.contains("at least one camera"), "{e}");
    let row = "Cam001,4112,3008,0,0,0,0,0,0,1,1,0.5,0.5\n";
    let e = calibration_error(&format!("{header}{row}{row}"));
    assert!(e.contains("twice"), "{e}");
    let cal = Calibration::parse(Path::new("c.csv"), &format!("{header}{row}")).unwrap();
    let e = cal.camera("Cam999", 1).unwrap_err().to_string();
    assert!(e.contains("Cam999") && e.contains("Cam001"), "{e}");
    assert!(cal.camera("Cam001", 0).is_err());
    let e = Calibration::read("/nonexistent/calibration.csv")
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/calibration.csv"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// PNG
// ---------------------------------------------------------------------------------------------

#[test]
fn png_writer_quantises_and_round_trips() {
    let dir = scratch("png");
    let path = dir.join("img.png");
    let pixels = [0.0f32, 0.5, 1.0, 2.0, -1.0, f32::NAN];
    pica::export::write_png_rgb(&path, 2, 1, &pixels).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (2, 1));
    assert_eq!(img.as_raw(), &[0, 128, 255, 255, 0, 0]);
    assert!(pica::export::write_png_rgb(&path, 3, 1, &pixels).is_err());
}

// ---------------------------------------------------------------------------------------------
// Spherical harmonics on Burn tensors
// ---------------------------------------------------------------------------------------------

mod sh_tensor {
    use super::Rng;
    use burn::tensor::{Tensor, TensorData};
    use glam::Vec3;
    use pica::splat::sh::{ShDegree, sh_to_rgb, sh_to_rgb_tensor};

    fn values(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_into_vec_as::<f32>().unwrap()
    }

    /// Random scene: coefficients with a large DC so no channel hits the clamp.
    fn scene(rng: &mut Rng, n: usize, k: usize) -> (Vec<f32>, Vec<f32>) {
        let coeffs = (0..n * k * 3)
            .map(|i| {
                if i % (k * 3) < 3 {
                    2.0
                } else {
                    rng.uniform(-0.5, 0.5) as f32
                }
            })
            .collect();
        let dirs = (0..n)
            .flat_map(|_| {
                (rng.unit_vector() * rng.uniform(0.5, 3.0))
                    .as_vec3()
                    .to_array()
            })
            .collect();
        (coeffs, dirs)
    }

    #[test]
    fn tensor_sh_matches_host_sh_for_every_degree() {
        let device = pica::backend::device(pica::config::BackendKind::Ndarray).unwrap();
        let mut rng = Rng(30);
        let n = 23;
        for degree in ShDegree::ALL {
            // Store degree-3 coefficients; lower degrees must ignore the extra ones.
            let (mut coeffs, dirs) = scene(&mut rng, n, 16);
            coeffs[2] = -9.0; // blue DC of Gaussian 0: below zero, checks the clamp
            let c = Tensor::<3>::from_data(TensorData::new(coeffs.clone(), [n, 16, 3]), &device);
            let d = Tensor::<2>::from_data(TensorData::new(dirs.clone(), [n, 3]), &device);
            let got = values(sh_to_rgb_tensor(degree, c, d).unwrap());
            for i in 0..n {
                let cs: Vec<[f32; 3]> = (0..16)
                    .map(|k| std::array::from_fn(|ch| coeffs[(i * 16 + k) * 3 + ch]))
                    .collect();
                let dir = Vec3::from_slice(&dirs[i * 3..i * 3 + 3]);
                let want = sh_to_rgb(degree, &cs, dir);
                for ch in 0..3 {
                    assert!(
                        (got[i * 3 + ch] - want[ch]).abs() < 1e-5,
                        "degree {degree:?} i {i}"
                    );
                }
            }
            assert_eq!(got[2], 0.0, "clamped channel");
        }
        let c = Tensor::<3>::zeros([2, 3, 3], &device);
        let d = Tensor::<2>::zeros([2, 3], &device);
        assert!(
            sh_to_rgb_tensor(ShDegree::D1, c, d).is_err(),
            "K = 3 < 4 rejected"
        );
    }

    #[test]
    fn tensor_sh_gradients_match_finite_differences() {
        let device = pica::backend::device(pica::config::BackendKind::Ndarray)
            .unwrap()
            .autodiff();
        let mut rng = Rng(31);
        let (n, k, degree) = (4, 16, ShDegree::D3);
        let (coeffs, dirs) = scene(&mut rng, n, k);
        let weights: Vec<f32> = (0..n * 3).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
        // L = Σ w · rgb, evaluated on the host in f64-accumulated f32 for the differences.
        let loss_host = |coeffs: &[f32], dirs: &[f32]| -> f64 {
            (0..n)
                .map(|i| {
                    let cs: Vec<[f32; 3]> = (0..k)
                        .map(|kk| std::array::from_fn(|ch| coeffs[(i * k + kk) * 3 + ch]))
                        .collect();
                    let rgb = sh_to_rgb(degree, &cs, Vec3::from_slice(&dirs[i * 3..i * 3 + 3]));
                    (0..3)
                        .map(|ch| weights[i * 3 + ch] as f64 * rgb[ch] as f64)
                        .sum::<f64>()
                })
                .sum()
        };
        let c = Tensor::<3>::from_data(TensorData::new(coeffs.clone(), [n, k, 3]), &device)
            .require_grad();
        let d =
            Tensor::<2>::from_data(TensorData::new(dirs.clone(), [n, 3]), &device).require_grad();
        let w = Tensor::<2>::from_data(TensorData::new(weights.clone(), [n, 3]), &device);
        let loss = (sh_to_rgb_tensor(degree, c.clone(), d.clone()).unwrap() * w).sum();
        let grads = loss.backward();
        let gc = c
            .grad(&grads)
            .unwrap()
            .into_data()
            .try_into_vec_as::<f32>()
            .unwrap();
        let gd = d
            .grad(&grads)
            .unwrap()
            .into_data()
            .try_into_vec_as::<f32>()
            .unwrap();
        let h = 1e-2f32;
        for (j, &g) in gc.iter().enumerate() {
            let (mut p, mut m) = (coeffs.clone(), coeffs.clone());
            p[j] += h;
            m[j] -= h;
            let fd = (loss_host(&p, &dirs) - loss_host(&m, &dirs)) / (2.0 * h as f64);
            assert!(
                (g as f64 - fd).abs() < 2e-3 * fd.abs().max(0.1),
                "coeff {j}: {g} vs {fd}"
            );
        }
        for (j, &g) in gd.iter().enumerate() {
            let (mut p, mut m) = (dirs.clone(), dirs.clone());
            p[j] += h;
            m[j] -= h;
            let fd = (loss_host(&coeffs, &p) - loss_host(&coeffs, &m)) / (2.0 * h as f64);
            assert!(
                (g as f64 - fd).abs() < 5e-3 * fd.abs().max(0.1),
                "dir {j}: {g} vs {fd}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Files from an independent writer (plyfile 1.1.2, scripts/make_render_fixtures.py)
// ---------------------------------------------------------------------------------------------

#[test]
fn reads_plyfile_written_fixtures_and_matches_numpy_sh_colours() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/render");
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let floats = |v: &serde_json::Value| -> Vec<f32> {
        fn walk(v: &serde_json::Value, out: &mut Vec<f32>) {
            match v {
                serde_json::Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
                x => out.push(x.as_f64().unwrap() as f32),
            }
        }
        let mut out = Vec::new();
        walk(v, &mut out);
        out
    };
    for file in ["plyfile_deg3.ply", "plyfile_deg1_ascii.ply"] {
        let want = &expected[file];
        let cloud = read_gaussian_ply(dir.join(file)).unwrap();
        assert_eq!(
            cloud.sh_degree().value() as u64,
            want["degree"].as_u64().unwrap(),
            "{file}"
        );
        let flat3 = |v: &[[f32; 3]]| v.iter().flatten().copied().collect::<Vec<f32>>();
        assert_eq!(flat3(cloud.means()), floats(&want["means"]), "{file} means");
        assert_eq!(
            flat3(cloud.log_scales()),
            floats(&want["log_scales"]),
            "{file} scales"
        );
        let rots: Vec<f32> = cloud.rotations().iter().flatten().copied().collect();
        assert_eq!(rots, floats(&want["rotations"]), "{file} rotations");
        assert_eq!(
            cloud.opacity_logits(),
            floats(&want["opacity_logits"]).as_slice()
        );
        assert_eq!(
            cloud.sh(),
            floats(&want["sh"]).as_slice(),
            "{file} SH [N,K,3]"
        );
        let eye = floats(&want["eye"]);
        let rgb = cloud.colors_from(Vec3::new(eye[0], eye[1], eye[2]));
        for (got, want) in flat3(&rgb).iter().zip(floats(&want["rgb"])) {
            assert!(
                (got - want).abs() < 1e-5,
                "{file}: colour {got} vs numpy {want}"
            );
        }
        // And our writer's canonical output reads back to the same cloud.
        let out = scratch("plyfile_fixture").join(file);
        write_gaussian_ply(&out, &cloud).unwrap();
        assert_eq!(read_gaussian_ply(&out).unwrap(), cloud);
    }
    // Our binary writer and plyfile agree byte for byte on the degree-3 file's body.
    let cloud = read_gaussian_ply(dir.join("plyfile_deg3.ply")).unwrap();
    let ours = scratch("plyfile_bytes").join("ours.ply");
    write_gaussian_ply(&ours, &cloud).unwrap();
    let (a, b) = (
        std::fs::read(&ours).unwrap(),
        std::fs::read(dir.join("plyfile_deg3.ply")).unwrap(),
    );
    assert_eq!(a[header_len(&a)..], b[header_len(&b)..]);
}

// ---------------------------------------------------------------------------------------------
// `pica render` end to end (the binary, the splat op, SH, calibration and PNG together)
// ---------------------------------------------------------------------------------------------

fn pica(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(args)
        .output()
        .expect("run the pica binary")
}

fn pica_ok(args: &[&str]) {
    let out = pica(args);
    assert!(
        out.status.success(),
        "pica {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn read_png(path: &Path) -> image::RgbImage {
    image::open(path).unwrap().to_rgb8()
}

/// Three small Gaussians (red, green, blue) at known world points, DC colour only.
fn three_gaussians() -> (Vec<Vec3>, [[f32; 3]; 3], GaussianCloud) {
    let means = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.5, 0.3, 0.0),
        Vec3::new(-0.6, -0.25, 0.5),
    ];
    let colors = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let cloud = GaussianCloud::from_baked_colors(
        &means,
        &[Vec3::splat(0.04); 3],
        &[
            Quat::IDENTITY,
            Quat::from_rotation_z(0.3),
            Quat::from_rotation_x(1.0),
        ],
        &[0.95; 3],
        &colors,
    )
    .unwrap();
    (means, colors, cloud)
}

#[test]
fn render_from_calibration_puts_each_gaussian_at_its_projected_pixel() {
    let dir = scratch("render_calibration");
    let (means, colors, cloud) = three_gaussians();
    let ply = dir.join("three.ply");
    write_gaussian_ply(&ply, &cloud).unwrap();
    // Camera at z = −3 looking along +z (identity camera-to-world), 96×64 px, f = 96 px.
    let csv = dir.join("calibration.csv");
    std::fs::write(
        &csv,
        "name,w,h,rx,ry,rz,tx,ty,tz,fx,fy,px,py\nCam001,96,64,0,0,0,0,0,-3,1.0,1.5,0.5,0.5\n",
    )
    .unwrap();
    let png = dir.join("out.png");
    let (ply_s, csv_s, png_s) = (
        ply.to_str().unwrap(),
        csv.to_str().unwrap(),
        png.to_str().unwrap(),
    );
    pica_ok(&[
        "render",
        "--ply",
        ply_s,
        "--calibration",
        csv_s,
        "--camera",
        "Cam001",
        "--out",
        png_s,
    ]);
    let img = read_png(&png);
    assert_eq!(img.dimensions(), (96, 64));

    for (m, rgb) in means.iter().zip(colors) {
        // Projection by hand: x_cam = X − (0,0,−3); u = 96·x/z + 48, v = 96·y/z + 32.
        let z = m.z + 3.0;
        let (u, v) = (96.0 * m.x / z + 48.0, 96.0 * m.y / z + 32.0);
        let px = img.get_pixel(u.floor() as u32, v.floor() as u32).0;
        for c in 0..3 {
            if rgb[c] == 1.0 {
                assert!(
                    px[c] > 150,
                    "gaussian at {m} should be bright at ({u}, {v}), got {px:?}"
                );
            } else {
                assert!(
                    px[c] < 40,
                    "gaussian at {m}: channel {c} should stay dark, got {px:?}"
                );
            }
        }
    }
    // Pixels far from every mean show the (black) background.
    for (x, y) in [(2, 2), (93, 2), (2, 61), (93, 61)] {
        assert_eq!(img.get_pixel(x, y).0, [0, 0, 0]);
    }
    // Bright pixels only where the means project: count of lit pixels is small.
    let lit = img.pixels().filter(|p| p.0.iter().any(|&c| c > 60)).count();
    assert!((3..=60).contains(&lit), "{lit} lit pixels");

    // Background option and downscaling.
    let png2 = dir.join("bg.png");
    pica_ok(&[
        "render",
        "--ply",
        ply_s,
        "--calibration",
        csv_s,
        "--camera",
        "Cam001",
        "--scale",
        "2",
        "--background",
        "0,0,1",
        "--out",
        png2.to_str().unwrap(),
    ]);
    let img2 = read_png(&png2);
    assert_eq!(img2.dimensions(), (48, 32));
    assert_eq!(img2.get_pixel(1, 1).0, [0, 0, 255]);
    let red = img2.get_pixel(24, 16).0;
    // Red Gaussian over a blue background: red = α, blue = T = 1 − α.
    let sum = red[0] as i32 + red[2] as i32;
    assert!(red[0] > 150 && (253..=257).contains(&sum), "{red:?}");
}

#[test]
fn render_evaluates_sh_along_the_view_direction() {
    let dir = scratch("render_sh");
    // One large Gaussian whose red channel follows Y_1,0 = C1·z: 0.5 + C1 seen along +z,
    // 0.5 − C1 seen along −z.
    let k = ShDegree::D1.num_coeffs();
    let mut sh = vec![0.0f32; k * 3];
    sh[2 * 3] = 1.0; // coefficient 2 (l=1, m=0), red
    let cloud = GaussianCloud::new(
        vec![[0.0, 0.0, 0.0]],
        vec![[(0.3f32).ln(); 3]],
        vec![[1.0, 0.0, 0.0, 0.0]],
        vec![pica::export::gaussian_cloud::logit(0.99)],
        ShDegree::D1,
        sh,
    )
    .unwrap();
    let ply = dir.join("sh.ply");
    write_gaussian_ply(&ply, &cloud).unwrap();
    let c1 = (3.0 / (4.0 * std::f32::consts::PI)).sqrt();
    for (eye, want) in [("0,0,-4", 0.5 + c1), ("0,0,4", 0.5 - c1)] {
        let png = dir.join("sh.png");
        pica_ok(&[
            "render",
            "--ply",
            ply.to_str().unwrap(),
            "--eye",
            eye,
            "--target",
            "0,0,0",
            "--fov",
            "40",
            "--width",
            "32",
            "--height",
            "32",
            "--out",
            png.to_str().unwrap(),
        ]);
        let img = read_png(&png);
        let centre = img.get_pixel(16, 16).0;
        // Centre pixel: α ≈ 0.99, so red ≈ 0.99·want; green = blue = 0.99·0.5.
        let red = centre[0] as f32 / 255.0;
        assert!(
            (red - 0.99 * want).abs() < 0.03,
            "eye {eye}: red {red}, want ≈ {}",
            0.99 * want
        );
        assert!(
            (centre[1] as f32 / 255.0 - 0.495).abs() < 0.03,
            "{centre:?}"
        );
    }
}

#[test]
fn look_at_and_the_same_camera_written_as_calibration_render_alike() {
    let dir = scratch("render_lookat");
    let (_, _, cloud) = three_gaussians();
    let ply = dir.join("three.ply");
    write_gaussian_ply(&ply, &cloud).unwrap();
    let (eye, target) = (Vec3::new(1.5, 1.0, -2.5), Vec3::new(0.0, 0.1, 0.1));
    let cam = Camera::look_at(eye, target, Vec3::Y, 50f32.to_radians(), 80, 60).unwrap();
    let csv = dir.join("calibration.csv");
    Calibration::from_cameras([("Look", &cam)])
        .unwrap()
        .write(&csv)
        .unwrap();
    let (a, b) = (dir.join("a.png"), dir.join("b.png"));
    pica_ok(&[
        "render",
        "--ply",
        ply.to_str().unwrap(),
        "--eye",
        "1.5,1,-2.5",
        "--target",
        "0,0.1,0.1",
        "--fov",
        "50",
        "--width",
        "80",
        "--height",
        "60",
        "--out",
        a.to_str().unwrap(),
    ]);
    pica_ok(&[
        "render",
        "--ply",
        ply.to_str().unwrap(),
        "--calibration",
        csv.to_str().unwrap(),
        "--camera",
        "Look",
        "--out",
        b.to_str().unwrap(),
    ]);
    let (ia, ib) = (read_png(&a), read_png(&b));
    assert_eq!(ia.dimensions(), ib.dimensions());
    let max_diff = ia
        .as_raw()
        .iter()
        .zip(ib.as_raw())
        .map(|(x, y)| (*x as i32 - *y as i32).abs())
        .max()
        .unwrap();
    assert!(max_diff <= 2, "images differ by {max_diff}");
    assert!(ia.as_raw().iter().any(|&v| v > 100), "something is visible");
}

#[test]
fn render_reports_bad_arguments_clearly() {
    let dir = scratch("render_errors");
    let (_, _, cloud) = three_gaussians();
    let ply = dir.join("three.ply");
    write_gaussian_ply(&ply, &cloud).unwrap();
    let csv = dir.join("calibration.csv");
    std::fs::write(
        &csv,
        "name,w,h,rx,ry,rz,tx,ty,tz,fx,fy,px,py\nCam001,96,64,0,0,0,0,0,-3,1,1.5,0.5,0.5\n",
    )
    .unwrap();
    let out_png = dir.join("never.png");
    let (p, c, o) = (
        ply.to_str().unwrap(),
        csv.to_str().unwrap(),
        out_png.to_str().unwrap(),
    );
    let err = |args: &[&str]| {
        let out = pica(args);
        assert!(!out.status.success(), "pica {args:?} should fail");
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    let e = err(&[
        "render",
        "--ply",
        p,
        "--calibration",
        c,
        "--camera",
        "Cam404",
        "--out",
        o,
    ]);
    assert!(e.contains("Cam404") && e.contains("Cam001"), "{e}");
    let e = err(&[
        "render",
        "--ply",
        "/nonexistent.ply",
        "--calibration",
        c,
        "--camera",
        "Cam001",
        "--out",
        o,
    ]);
    assert!(e.contains("/nonexistent.ply"), "{e}");
    let e = err(&[
        "render", "--ply", p, "--eye", "0,0", "--target", "0,0,0", "--out", o,
    ]);
    assert!(e.contains("x,y,z"), "{e}");
    let e = err(&[
        "render", "--ply", p, "--eye", "0,0,1", "--target", "0,0,1", "--out", o,
    ]);
    assert!(e.contains("eye and target"), "{e}");
    let e = err(&["render", "--ply", p, "--out", o]);
    assert!(e.contains("--calibration") || e.contains("--eye"), "{e}");
    let e = err(&[
        "render",
        "--ply",
        p,
        "--eye",
        "0,0,-3",
        "--target",
        "0,0,0",
        "--background",
        "2,0,0",
        "--out",
        o,
    ]);
    assert!(e.contains("--background"), "{e}");
    assert!(!out_png.exists(), "no output on error");
}
