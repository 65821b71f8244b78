//! The ground-truth textured rasterizer: projection agrees with `Camera::project`, coverage
//! matches analytic areas, the z-buffer keeps the nearest surface, textures map as specified.

use glam::{Mat3, Vec2, Vec3};
use pica::capture::Camera;
use pica::geometry::Mesh;
use pica::synth::raster::{Shading, Surface, render};
use pica::synth::texture::{Texture, garment_texture, value_noise};

fn front_camera(w: u32, h: u32) -> Camera {
    // At z = -3 looking along +z (world), image y down = world -y.
    Camera::look_at(Vec3::new(0.0, 0.0, -3.0), Vec3::ZERO, Vec3::Y, 0.8, w, h).unwrap()
}

/// A square in the plane z = `z`, spanning [-r, r]², two triangles, UVs over [0,1]².
fn quad(r: f32, z: f32) -> (Mesh, Vec<[Vec2; 3]>) {
    let p = vec![
        Vec3::new(-r, -r, z),
        Vec3::new(r, -r, z),
        Vec3::new(r, r, z),
        Vec3::new(-r, r, z),
    ];
    let uv = [
        Vec2::new(0.0, 1.0),
        Vec2::new(1.0, 1.0),
        Vec2::new(1.0, 0.0),
        Vec2::new(0.0, 0.0),
    ];
    let faces = vec![[0, 1, 2], [0, 2, 3]];
    let uvs = faces
        .iter()
        .map(|f: &[u32; 3]| f.map(|i| uv[i as usize]))
        .collect();
    (Mesh::new(p, faces).unwrap(), uvs)
}

fn flat_light() -> Shading {
    // Light towards the camera: a camera-facing quad gets n·l = 1, so colour = albedo.
    Shading {
        light_dir: Vec3::new(0.0, 0.0, -1.0),
        ambient: 0.0,
        diffuse: 1.0,
    }
}

#[test]
fn marker_lands_where_the_camera_projects_it() {
    let cam = Camera::new(
        Mat3::from_rotation_y(0.3),
        Vec3::new(0.1, -0.2, 3.0),
        300.0,
        310.0,
        61.0,
        47.0,
        128,
        96,
    )
    .unwrap();
    let target = Vec3::new(0.15, 0.1, 0.2);
    let px = cam.project(target).unwrap();
    // A tiny triangle around the target, facing the camera.
    let c = cam.center();
    let n = (c - target).normalize();
    let t1 = n.any_orthonormal_vector();
    let t2 = n.cross(t1);
    let r = 0.05;
    let mesh = Mesh::new(
        vec![
            target + t1 * r,
            target + (t2 * 0.866 - t1 * 0.5) * r,
            target + (-t2 * 0.866 - t1 * 0.5) * r,
        ],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let tex = Texture::solid(Vec3::new(1.0, 0.0, 0.0));
    let s = Surface {
        mesh: &mesh,
        uvs: None,
        texture: &tex,
        label: 1.0,
    };
    let f = render(&[s], &cam, &Shading::default(), 3);
    let (bx, by) = (px.x.floor() as u32, px.y.floor() as u32);
    let i = f.index(bx, by);
    assert!(
        f.mask[i] > 0.99,
        "mask at projected pixel {px}: {}",
        f.mask[i]
    );
    assert!(f.rgb[i].x > 0.3 && f.rgb[i].y == 0.0, "{:?}", f.rgb[i]);
    assert_eq!(f.label[i], f.mask[i]);
    // The centroid of the mask is the projected point.
    let (mut sx, mut sy, mut sm) = (0.0, 0.0, 0.0);
    for y in 0..f.height {
        for x in 0..f.width {
            let m = f.mask[f.index(x, y)];
            sx += m * (x as f32 + 0.5);
            sy += m * (y as f32 + 0.5);
            sm += m;
        }
    }
    let centroid = Vec2::new(sx / sm, sy / sm);
    assert!(
        (centroid - px).length() < 0.35,
        "centroid {centroid} vs projection {px}"
    );
}

#[test]
fn coverage_matches_the_projected_area() {
    let cam = front_camera(64, 64);
    let mesh = Mesh::new(
        vec![
            Vec3::new(-0.5, -0.4, 0.0),
            Vec3::new(0.6, -0.3, 0.0),
            Vec3::new(0.1, 0.5, 0.0),
        ],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let tex = Texture::solid(Vec3::ONE);
    let f = render(
        &[Surface {
            mesh: &mesh,
            uvs: None,
            texture: &tex,
            label: 0.0,
        }],
        &cam,
        &flat_light(),
        4,
    );
    let p: Vec<Vec2> = mesh
        .positions
        .iter()
        .map(|&v| cam.project(v).unwrap())
        .collect();
    let analytic = 0.5 * ((p[1] - p[0]).perp_dot(p[2] - p[0])).abs();
    let covered: f32 = f.mask.iter().sum();
    assert!(
        (covered - analytic).abs() / analytic < 0.01,
        "covered {covered} analytic {analytic}"
    );
    assert!(f.label.iter().all(|&l| l == 0.0));
}

#[test]
fn nearer_surface_wins_in_any_draw_order() {
    let cam = front_camera(32, 32);
    let (near, _) = quad(0.3, -0.5);
    let (far, _) = quad(2.0, 0.5);
    let red = Texture::solid(Vec3::new(1.0, 0.0, 0.0));
    let blue = Texture::solid(Vec3::new(0.0, 0.0, 1.0));
    let a = Surface {
        mesh: &near,
        uvs: None,
        texture: &red,
        label: 1.0,
    };
    let b = Surface {
        mesh: &far,
        uvs: None,
        texture: &blue,
        label: 0.0,
    };
    let f1 = render(&[a, b], &cam, &flat_light(), 2);
    let f2 = render(&[b, a], &cam, &flat_light(), 2);
    assert_eq!(f1, f2);
    let c = f1.index(16, 16);
    assert!(f1.rgb[c].x > 0.99 && f1.rgb[c].z == 0.0);
    assert_eq!(f1.label[c], 1.0);
    // Outside the near quad but inside the far one: blue, label 0.
    let o = f1.index(16, 3);
    assert!(f1.rgb[o].z > 0.99 && f1.rgb[o].x == 0.0, "{:?}", f1.rgb[o]);
    assert_eq!(f1.label[o], 0.0);
    assert_eq!(f1.mask[o], 1.0);
}

#[test]
fn texture_maps_perspective_correctly() {
    // A quad seen at an angle: the pixel where a world point projects shows the texel of that
    // point's UV (perspective-correct, not screen-affine, interpolation).
    let cam = Camera::look_at(Vec3::new(1.5, 0.2, -2.0), Vec3::ZERO, Vec3::Y, 0.9, 96, 96).unwrap();
    let (mesh, uvs) = quad(0.8, 0.0);
    let tex = Texture::from_fn(64, 64, |u, v| Vec3::new(u, v, 0.5));
    let shading = Shading {
        light_dir: Vec3::new(0.0, 0.0, -1.0),
        ambient: 1.0,
        diffuse: 0.0,
    };
    let f = render(
        &[Surface {
            mesh: &mesh,
            uvs: Some(&uvs),
            texture: &tex,
            label: 0.0,
        }],
        &cam,
        &shading,
        1,
    );
    for &(u, v) in &[(0.25f32, 0.3f32), (0.7, 0.6), (0.5, 0.5), (0.35, 0.8)] {
        // World point with these UVs: x = -0.8 + 1.6u, y = 0.8 - 1.6v.
        let w = Vec3::new(-0.8 + 1.6 * u, 0.8 - 1.6 * v, 0.0);
        let p = cam.project(w).unwrap();
        let i = f.index(p.x as u32, p.y as u32);
        let got = f.rgb[i];
        // Within a pixel's worth of UV change.
        assert!(
            (got.x - u).abs() < 0.03 && (got.y - v).abs() < 0.03,
            "uv ({u},{v}) got {got:?}"
        );
    }
}

#[test]
fn lambert_shading_follows_the_light() {
    let cam = front_camera(16, 16);
    let (mesh, _) = quad(1.0, 0.0);
    let tex = Texture::solid(Vec3::splat(0.8));
    let surf = Surface {
        mesh: &mesh,
        uvs: None,
        texture: &tex,
        label: 0.0,
    };
    let angle = 1.0f32;
    let shading = Shading {
        light_dir: Vec3::new(angle.sin(), 0.0, -angle.cos()),
        ambient: 0.1,
        diffuse: 0.9,
    };
    let f = render(&[surf], &cam, &shading, 1);
    let expect = 0.8 * (0.1 + 0.9 * angle.cos());
    let got = f.rgb[f.index(8, 8)].x;
    assert!((got - expect).abs() < 1e-5, "{got} vs {expect}");
    // Two-sided: the back of the quad, seen from behind, is lit the same way with the light
    // mirrored.
    let back_cam =
        Camera::look_at(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 0.8, 16, 16).unwrap();
    let mirrored = Shading {
        light_dir: Vec3::new(angle.sin(), 0.0, angle.cos()),
        ..shading
    };
    let b = render(&[surf], &back_cam, &mirrored, 1);
    assert!((b.rgb[b.index(8, 8)].x - expect).abs() < 1e-5);
}

#[test]
fn rendering_and_textures_are_deterministic() {
    let cam = front_camera(40, 30);
    let (mesh, uvs) = quad(0.7, 0.0);
    let tex = garment_texture(64, Vec3::new(0.7, 0.2, 0.2), Vec3::new(0.1, 0.3, 0.8), 7);
    let surf = Surface {
        mesh: &mesh,
        uvs: Some(&uvs),
        texture: &tex,
        label: 1.0,
    };
    let a = render(&[surf], &cam, &Shading::default(), 2);
    let b = render(&[surf], &cam, &Shading::default(), 2);
    assert_eq!(a, b);
    // The garment texture has real detail: many distinct values and visible contrast.
    let lum: Vec<f32> = tex.texels.iter().map(|c| c.x + c.y + c.z).collect();
    let (lo, hi) = lum
        .iter()
        .fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    assert!(hi - lo > 0.5, "contrast {lo}..{hi}");
    assert!(value_noise(Vec2::new(0.3, 0.7), 1) != value_noise(Vec2::new(0.3, 0.7), 2));
}
