//! Built-in cloth scenes with known answers: a square cloth pinned at its four corners sagging
//! under gravity, and a cone-shaped skirt pinned at its waist to a capsule body that sways,
//! twists and tilts.

use super::sequence::BodyMotion;
use glam::{DQuat, DVec3};
use std::f64::consts::PI;

/// A garment, its pinned vertices and what drives it.
#[derive(Debug, Clone)]
pub struct Scene {
    pub name: &'static str,
    pub rest: Vec<DVec3>,
    pub faces: Vec<[usize; 3]>,
    pub pinned: Vec<usize>,
    /// Positions of the pinned vertices at each frame `0..=frames` (`None`: they stay at rest).
    pub pin_trajectory: Option<Vec<Vec<DVec3>>>,
    /// The body at each frame `0..=frames`.
    pub body: Option<BodyMotion>,
}

/// A horizontal square cloth of side `size` at height `height`, `cells × cells` quads split
/// in the "union jack" pattern (diagonals alternate), pinned at its four corners. With an even
/// `cells` the mesh is symmetric under `x → −x` and `z → −z`, so the settled shape must be too.
pub fn pinned_square(cells: usize, size: f64, height: f64) -> Scene {
    let cells = cells.max(2) + cells % 2;
    let n = cells + 1;
    let h = size / cells as f64;
    let mut rest = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            rest.push(DVec3::new(
                -0.5 * size + i as f64 * h,
                height,
                -0.5 * size + j as f64 * h,
            ));
        }
    }
    let id = |i: usize, j: usize| j * n + i;
    let mut faces = Vec::with_capacity(2 * cells * cells);
    for j in 0..cells {
        for i in 0..cells {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            // Counter-clockwise seen from +y (normal up): a → d → c → b.
            if (i + j) % 2 == 0 {
                faces.push([a, d, c]);
                faces.push([a, c, b]);
            } else {
                faces.push([a, d, b]);
                faces.push([b, d, c]);
            }
        }
    }
    let pinned = vec![id(0, 0), id(cells, 0), id(0, cells), id(cells, cells)];
    Scene {
        name: "square",
        rest,
        faces,
        pinned,
        pin_trajectory: None,
        body: None,
    }
}

/// The index of the mirror image of vertex `v` of [`pinned_square`] under `x → −x`.
pub fn square_mirror_x(cells: usize, v: usize) -> usize {
    let cells = cells.max(2) + cells % 2;
    let n = cells + 1;
    let (i, j) = (v % n, v / n);
    j * n + (cells - i)
}

/// A closed capsule along y (cylinder radius `radius`, half-length `half_length` between the
/// hemisphere centres), `around` segments and `cap_rings` rings per hemisphere, wound outward.
pub fn capsule_mesh(
    radius: f64,
    half_length: f64,
    around: usize,
    cap_rings: usize,
    body_rings: usize,
) -> (Vec<DVec3>, Vec<[usize; 3]>) {
    let around = around.max(3);
    let cap_rings = cap_rings.max(1);
    let body_rings = body_rings.max(1);
    // Ring heights and radii from the top pole (excluded) to the bottom pole (excluded).
    let mut rings: Vec<(f64, f64)> = Vec::new();
    for k in 1..=cap_rings {
        let phi = 0.5 * PI * k as f64 / cap_rings as f64;
        rings.push((half_length + radius * phi.cos(), radius * phi.sin()));
    }
    for k in 1..body_rings {
        let y = half_length - 2.0 * half_length * k as f64 / body_rings as f64;
        rings.push((y, radius));
    }
    for k in 0..cap_rings {
        let phi = 0.5 * PI * k as f64 / cap_rings as f64;
        rings.push((-half_length - radius * phi.sin(), radius * phi.cos()));
    }
    let mut positions = vec![DVec3::new(0.0, half_length + radius, 0.0)];
    for &(y, r) in &rings {
        for a in 0..around {
            let t = 2.0 * PI * a as f64 / around as f64;
            positions.push(DVec3::new(r * t.cos(), y, r * t.sin()));
        }
    }
    let bottom = positions.len();
    positions.push(DVec3::new(0.0, -half_length - radius, 0.0));
    let ring = |k: usize, a: usize| 1 + k * around + a % around;
    let mut faces = Vec::new();
    // Outward winding: seen from outside, counter-clockwise. Angle t grows from +x towards +z.
    for a in 0..around {
        faces.push([0, ring(0, a + 1), ring(0, a)]);
    }
    for k in 0..rings.len() - 1 {
        for a in 0..around {
            let (p, q, r, s) = (
                ring(k, a),
                ring(k, a + 1),
                ring(k + 1, a + 1),
                ring(k + 1, a),
            );
            faces.push([p, q, r]);
            faces.push([p, r, s]);
        }
    }
    let last = rings.len() - 1;
    for a in 0..around {
        faces.push([bottom, ring(last, a), ring(last, a + 1)]);
    }
    (positions, faces)
}

/// The rigid motion of the skirt scene's body at time `t` (s): sway along x, twist about y,
/// tilt about z, all starting at the identity.
pub fn capsule_motion(t: f64) -> (DQuat, DVec3) {
    let sway = 0.05 * (2.0 * PI * 0.75 * t).sin();
    let twist = 0.6 * (2.0 * PI * 0.5 * t).sin();
    let tilt = 0.25 * (2.0 * PI * 0.4 * t).sin();
    let rot = DQuat::from_rotation_z(tilt) * DQuat::from_rotation_y(twist);
    (rot, DVec3::new(sway, 0.0, 0.0))
}

/// Resolution of the skirt scene.
#[derive(Debug, Clone, Copy)]
pub struct SkirtResolution {
    /// Vertices around each ring of the skirt.
    pub around: usize,
    /// Rings from waist to hem.
    pub rings: usize,
}

impl Default for SkirtResolution {
    fn default() -> Self {
        Self {
            around: 32,
            rings: 12,
        }
    }
}

/// A cone skirt (waist radius 12.5 cm, hem 15 cm, 35 cm long) around a capsule of radius 12 cm
/// whose waist ring is pinned to the body; the body moves by [`capsule_motion`] for `frames`
/// frames at `fps`.
pub fn skirt_on_capsule(frames: usize, fps: f64, res: SkirtResolution) -> Scene {
    let (radius, half_length) = (0.12, 0.25);
    let (waist_y, length, waist_r, hem_r) = (0.2, 0.35, radius + 0.005, radius + 0.03);
    let around = res.around.max(6);
    let rings = res.rings.max(2);
    let mut rest = Vec::with_capacity(around * rings);
    for k in 0..rings {
        let s = k as f64 / (rings - 1) as f64;
        let y = waist_y - s * length;
        let r = waist_r + s * (hem_r - waist_r);
        for a in 0..around {
            let t = 2.0 * PI * a as f64 / around as f64;
            rest.push(DVec3::new(r * t.cos(), y, r * t.sin()));
        }
    }
    let id = |k: usize, a: usize| k * around + a % around;
    let mut faces = Vec::new();
    for k in 0..rings - 1 {
        for a in 0..around {
            let (p, q, r, s) = (id(k, a), id(k, a + 1), id(k + 1, a + 1), id(k + 1, a));
            faces.push([p, q, r]);
            faces.push([p, r, s]);
        }
    }
    let pinned: Vec<usize> = (0..around).collect();
    let (body_rest, body_faces) = capsule_mesh(radius, half_length, 32, 6, 10);
    let mut body_frames = Vec::with_capacity(frames + 1);
    let mut pin_frames = Vec::with_capacity(frames + 1);
    for f in 0..=frames {
        let (rot, tr) = capsule_motion(f as f64 / fps);
        body_frames.push(body_rest.iter().map(|p| rot * *p + tr).collect());
        pin_frames.push(pinned.iter().map(|&v| rot * rest[v] + tr).collect());
    }
    Scene {
        name: "skirt",
        rest,
        faces,
        pinned,
        pin_trajectory: Some(pin_frames),
        body: Some(BodyMotion {
            faces: body_faces,
            frames: body_frames,
        }),
    }
}
