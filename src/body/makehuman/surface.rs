//! Surface queries used by the importer: closest point on a triangle mesh (an AABB tree),
//! attribute transfer by closest point + barycentric interpolation, and joints written as sparse
//! convex combinations of surface vertices.

use crate::geometry::Mesh;
use glam::{DVec3, Vec3};

/// A point on a mesh: face index and barycentric weights of its three corners.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    pub face: u32,
    pub bary: [f32; 3],
    pub dist2: f32,
}

/// Closest point on triangle `abc` to `p` (Ericson, Real-Time Collision Detection §5.1.5),
/// as barycentric weights.
pub fn closest_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> [f32; 3] {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    [1.0 - v - w, v, w]
}

#[derive(Debug, Clone, Copy)]
struct Node {
    lo: Vec3,
    hi: Vec3,
    /// Leaf: `count > 0`, triangles `first..first+count` of `order`; inner: children `first`,
    /// `first + 1`.
    first: u32,
    count: u32,
}

/// Axis-aligned bounding-box tree over a mesh's triangles for closest-point queries.
pub struct ClosestPoint<'m> {
    mesh: &'m Mesh,
    nodes: Vec<Node>,
    order: Vec<u32>,
}

const LEAF_SIZE: usize = 4;

impl<'m> ClosestPoint<'m> {
    /// Builds the tree (median split on the longest axis of the centroids).
    pub fn new(mesh: &'m Mesh) -> Self {
        let centroids: Vec<Vec3> = (0..mesh.face_count())
            .map(|f| {
                let [a, b, c] = mesh.triangle(f);
                (a + b + c) / 3.0
            })
            .collect();
        let mut order: Vec<u32> = (0..mesh.face_count() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * mesh.face_count() / LEAF_SIZE + 1);
        nodes.push(Node {
            lo: Vec3::ZERO,
            hi: Vec3::ZERO,
            first: 0,
            count: 0,
        });
        // (node index, range start, range end)
        let mut stack = vec![(0usize, 0usize, order.len())];
        while let Some((ni, s, e)) = stack.pop() {
            let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            for &f in &order[s..e] {
                for p in mesh.triangle(f as usize) {
                    lo = lo.min(p);
                    hi = hi.max(p);
                }
            }
            nodes[ni].lo = lo;
            nodes[ni].hi = hi;
            if e - s <= LEAF_SIZE {
                nodes[ni].first = s as u32;
                nodes[ni].count = (e - s) as u32;
                continue;
            }
            let (mut clo, mut chi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            for &f in &order[s..e] {
                clo = clo.min(centroids[f as usize]);
                chi = chi.max(centroids[f as usize]);
            }
            let ext = chi - clo;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = (s + e) / 2;
            order[s..e].select_nth_unstable_by(mid - s, |&x, &y| {
                centroids[x as usize][axis].total_cmp(&centroids[y as usize][axis])
            });
            let left = nodes.len();
            nodes.push(nodes[ni]);
            nodes.push(nodes[ni]);
            nodes[ni].first = left as u32;
            nodes[ni].count = 0;
            stack.push((left, s, mid));
            stack.push((left + 1, mid, e));
        }
        Self { mesh, nodes, order }
    }

    /// The closest point of the mesh to `p` (`None` only for a mesh without faces).
    pub fn query(&self, p: Vec3) -> Option<SurfacePoint> {
        self.query_filtered(p, |_| true)
    }

    /// The closest point among the faces for which `keep(face)` holds.
    pub fn query_filtered(&self, p: Vec3, keep: impl Fn(u32) -> bool) -> Option<SurfacePoint> {
        if self.mesh.face_count() == 0 {
            return None;
        }
        let box_dist2 = |n: &Node| {
            let d = (n.lo - p).max(Vec3::ZERO).max(p - n.hi);
            d.length_squared()
        };
        let mut best: Option<SurfacePoint> = None;
        let mut best_d2 = f32::INFINITY;
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let n = &self.nodes[ni];
            if box_dist2(n) > best_d2 {
                continue;
            }
            if n.count > 0 {
                for &f in &self.order[n.first as usize..(n.first + n.count) as usize] {
                    if !keep(f) {
                        continue;
                    }
                    let [a, b, c] = self.mesh.triangle(f as usize);
                    let w = closest_on_triangle(p, a, b, c);
                    let q = a * w[0] + b * w[1] + c * w[2];
                    let d2 = (q - p).length_squared();
                    if d2 < best_d2 {
                        best_d2 = d2;
                        best = Some(SurfacePoint {
                            face: f,
                            bary: w,
                            dist2: d2,
                        });
                    }
                }
            } else {
                let (l, r) = (n.first as usize, n.first as usize + 1);
                let (dl, dr) = (box_dist2(&self.nodes[l]), box_dist2(&self.nodes[r]));
                // Visit the nearer child first (pushed last).
                if dl < dr {
                    stack.push(r);
                    stack.push(l);
                } else {
                    stack.push(l);
                    stack.push(r);
                }
            }
        }
        best
    }
}

/// Interpolates per-vertex rows of `values` (row-major, `width` per vertex) at a surface point.
pub fn interpolate_row(
    mesh: &Mesh,
    values: &[f32],
    width: usize,
    at: &SurfacePoint,
    out: &mut [f32],
) {
    out.iter_mut().for_each(|x| *x = 0.0);
    let f = mesh.faces[at.face as usize];
    for k in 0..3 {
        let w = at.bary[k];
        let row = &values[f[k] as usize * width..(f[k] as usize + 1) * width];
        for (o, v) in out.iter_mut().zip(row) {
            *o += w * v;
        }
    }
}

/// A joint position written as a convex combination of mesh vertices.
#[derive(Debug, Clone, PartialEq)]
pub struct VertexCombination {
    /// `(vertex, weight)`, weights ≥ 0 summing to 1.
    pub weights: Vec<(u32, f64)>,
    /// Distance between the combination and the point it stands for (0 up to rounding when the
    /// point is inside the closed mesh; the closest-point distance otherwise).
    pub residual: f64,
}

/// Directions tried for the chord through a joint: 3 axes, 6 face and 4 body diagonals.
fn chord_directions() -> Vec<DVec3> {
    let mut d = vec![DVec3::X, DVec3::Y, DVec3::Z];
    for (a, b) in [
        (DVec3::X, DVec3::Y),
        (DVec3::Y, DVec3::Z),
        (DVec3::Z, DVec3::X),
    ] {
        d.push((a + b).normalize());
        d.push((a - b).normalize());
    }
    for s in [
        DVec3::new(1.0, 1.0, 1.0),
        DVec3::new(1.0, 1.0, -1.0),
        DVec3::new(1.0, -1.0, 1.0),
        DVec3::new(-1.0, 1.0, 1.0),
    ] {
        d.push(s.normalize());
    }
    d
}

/// Line–triangle intersection (Möller–Trumbore, two-sided, any `t`): `(t, [wa, wb, wc])`.
fn line_triangle(o: DVec3, d: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<(f64, [f64; 3])> {
    let e1 = b - a;
    let e2 = c - a;
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det.abs() < 1e-14 * e1.length() * e2.length() {
        return None;
    }
    let inv = 1.0 / det;
    let tv = o - a;
    let u = tv.dot(pv) * inv;
    if !(-1e-12..=1.0 + 1e-12).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv;
    if v < -1e-12 || u + v > 1.0 + 1e-12 {
        return None;
    }
    let t = e2.dot(qv) * inv;
    let (u, v) = (u.clamp(0.0, 1.0), v.clamp(0.0, 1.0 - u.clamp(0.0, 1.0)));
    Some((t, [1.0 - u - v, u, v]))
}

/// Writes `p` as a sparse convex combination of at most six vertices of `mesh` whose value on
/// the mesh is `p` itself (up to rounding): among 13 lines through `p`, the one with the shortest
/// chord `[a, b]` between its nearest surface hits on either side; then
/// `p = α·a + (1−α)·b`, `α = −t_b / (t_a − t_b)`, with `a`, `b` barycentric in their triangles.
/// When no line hits the surface on both sides (`p` outside a closed mesh, or the mesh open
/// around it), falls back to the barycentric weights of the closest surface point and reports
/// its distance as the residual.
pub fn convex_vertex_combination(
    mesh: &Mesh,
    tree: &ClosestPoint<'_>,
    p: DVec3,
) -> VertexCombination {
    let tris: Vec<[DVec3; 3]> = (0..mesh.face_count())
        .map(|f| mesh.triangle(f).map(Vec3::as_dvec3))
        .collect();
    let mut best: Option<(f64, VertexCombination)> = None;
    for d in chord_directions() {
        let mut ahead: Option<(f64, usize, [f64; 3])> = None;
        let mut behind: Option<(f64, usize, [f64; 3])> = None;
        for (fi, [a, b, c]) in tris.iter().enumerate() {
            if let Some((t, w)) = line_triangle(p, d, *a, *b, *c) {
                if t >= 0.0 {
                    if ahead.is_none_or(|(ta, _, _)| t < ta) {
                        ahead = Some((t, fi, w));
                    }
                } else if behind.is_none_or(|(tb, _, _)| t > tb) {
                    behind = Some((t, fi, w));
                }
            }
        }
        let (Some((ta, fa, wa)), Some((tb, fb, wb))) = (ahead, behind) else {
            continue;
        };
        let len = ta - tb;
        if best.as_ref().is_some_and(|(l, _)| *l <= len) {
            continue;
        }
        let alpha = if len > 0.0 { -tb / len } else { 0.5 };
        let mut weights: Vec<(u32, f64)> = Vec::with_capacity(6);
        for (f, w, s) in [(fa, wa, alpha), (fb, wb, 1.0 - alpha)] {
            for k in 0..3 {
                let v = mesh.faces[f][k];
                let x = s * w[k];
                if x <= 0.0 {
                    continue;
                }
                match weights.iter_mut().find(|(u, _)| *u == v) {
                    Some((_, acc)) => *acc += x,
                    None => weights.push((v, x)),
                }
            }
        }
        let total: f64 = weights.iter().map(|(_, w)| w).sum();
        weights.iter_mut().for_each(|(_, w)| *w /= total);
        let residual = (combine(mesh, &weights) - p).length();
        best = Some((len, VertexCombination { weights, residual }));
    }
    if let Some((_, c)) = best {
        return c;
    }
    let sp = tree
        .query(p.as_vec3())
        .expect("a mesh with faces (checked by the importer)");
    let f = mesh.faces[sp.face as usize];
    let weights: Vec<(u32, f64)> = (0..3)
        .filter(|&k| sp.bary[k] > 0.0)
        .map(|k| (f[k], sp.bary[k] as f64))
        .collect();
    let residual = (combine(mesh, &weights) - p).length();
    VertexCombination { weights, residual }
}

fn combine(mesh: &Mesh, weights: &[(u32, f64)]) -> DVec3 {
    weights
        .iter()
        .map(|&(v, w)| mesh.positions[v as usize].as_dvec3() * w)
        .sum()
}
