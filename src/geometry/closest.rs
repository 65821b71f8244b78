//! Closest point on a triangle mesh: the exact point–triangle closest point (Ericson,
//! *Real-Time Collision Detection* §5.1.5, Voronoi-region tests) accelerated by a bounding-volume
//! hierarchy over the faces, with rayon batch queries and a cheap refit for moving meshes.

use super::Mesh;
use crate::{Error, Result};
use glam::Vec3;
use rayon::prelude::*;

/// The closest point of a mesh to a query: the face it lies on, its barycentric coordinates in
/// that face (`point = Σ bary[i] · p_i`, summing to 1, all ≥ 0), and the Euclidean distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPoint {
    pub face: u32,
    pub bary: [f32; 3],
    pub point: Vec3,
    pub distance: f32,
}

impl ClosestPoint {
    /// Interpolates per-vertex values at the closest point, `Σ_k bary[k] · values[faces[face][k]]`
    /// (e.g. vertex normals for a smooth collision normal, or skinning data). `faces` must be the
    /// mesh the point was found on.
    pub fn interpolate(&self, faces: &[[u32; 3]], values: &[Vec3]) -> Vec3 {
        let f = faces[self.face as usize];
        (0..3).fold(Vec3::ZERO, |acc, k| {
            acc + self.bary[k] * values[f[k] as usize]
        })
    }

    /// Signed distance of `query` to the surface, positive on the side the interpolated normal
    /// points to: `sign((query − point) · n(bary)) · distance` with `n` from `vertex_normals`.
    pub fn signed_distance(&self, query: Vec3, faces: &[[u32; 3]], vertex_normals: &[Vec3]) -> f32 {
        let n = self.interpolate(faces, vertex_normals);
        if (query - self.point).dot(n) < 0.0 {
            -self.distance
        } else {
            self.distance
        }
    }
}

/// Closest point to `p` on triangle `(a, b, c)` and its barycentrics `(u, v, w)`,
/// `q = u a + v b + w c`. Classifies `p` against the triangle's vertex, edge and face Voronoi
/// regions with the dot products `d1 … d6` of Ericson §5.1.5; degenerate triangles fall back to
/// the closest point on their three edges.
pub fn closest_point_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (Vec3, [f32; 3]) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [1.0, 0.0, 0.0]);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + v * ab, [1.0 - v, v, 0.0]);
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + w * ac, [1.0 - w, 0.0, w]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + w * (c - b), [0.0, 1.0 - w, w]);
    }
    let sum = va + vb + vc;
    if sum.abs() <= f32::MIN_POSITIVE || !sum.is_finite() {
        return closest_on_edges(p, a, b, c);
    }
    let v = vb / sum;
    let w = vc / sum;
    (a + v * ab + w * ac, [1.0 - v - w, v, w])
}

/// Closest point on the three edges of a (degenerate) triangle.
fn closest_on_edges(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (Vec3, [f32; 3]) {
    let seg = |x: Vec3, y: Vec3| {
        let d = y - x;
        let l2 = d.length_squared();
        let t = if l2 > 0.0 {
            ((p - x).dot(d) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (x + t * d, t)
    };
    let (qab, t0) = seg(a, b);
    let (qbc, t1) = seg(b, c);
    let (qca, t2) = seg(c, a);
    let cands = [
        (qab, [1.0 - t0, t0, 0.0]),
        (qbc, [0.0, 1.0 - t1, t1]),
        (qca, [t2, 0.0, 1.0 - t2]),
    ];
    cands
        .into_iter()
        .min_by(|x, y| x.0.distance_squared(p).total_cmp(&y.0.distance_squared(p)))
        .expect("three candidates")
}

/// Brute-force closest point over every face (reference for tests; O(faces) per query).
pub fn closest_point_brute_force(mesh: &Mesh, p: Vec3) -> Option<ClosestPoint> {
    (0..mesh.face_count())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            let (q, bary) = closest_point_on_triangle(p, a, b, c);
            ClosestPoint {
                face: f as u32,
                bary,
                point: q,
                distance: q.distance(p),
            }
        })
        .min_by(|x, y| x.distance.total_cmp(&y.distance))
}

fn check_finite(queries: &[Vec3]) -> Result<()> {
    match queries.iter().position(|q| !q.is_finite()) {
        Some(i) => Err(Error::invalid(
            "closest-point queries",
            format!("query {i} is not finite: {}", queries[i]),
        )),
        None => Ok(()),
    }
}

const LEAF_SIZE: usize = 4;

#[derive(Debug, Clone, Copy)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Leaf: first triangle slot. Inner: index of the right child (the left child is `self + 1`).
    index: u32,
    /// Triangle count for a leaf, 0 for an inner node.
    count: u32,
}

impl Node {
    /// Squared distance from `p` to the box (0 inside).
    #[inline]
    fn distance_squared(&self, p: Vec3) -> f32 {
        let d = (self.min - p).max(p - self.max).max(Vec3::ZERO);
        d.length_squared()
    }
}

/// A bounding-volume hierarchy over a mesh's triangles (median split on the longest axis of the
/// centroid bounds, leaves of ≤ 4 triangles, depth-first node layout) for closest-point queries.
#[derive(Debug, Clone)]
pub struct TriangleBvh {
    nodes: Vec<Node>,
    /// Triangle corners in leaf order.
    tris: Vec<[Vec3; 3]>,
    /// Original face index of each triangle slot.
    face_ids: Vec<u32>,
    /// Connectivity, for refits.
    faces: Vec<[u32; 3]>,
    vertex_count: usize,
}

impl TriangleBvh {
    /// Builds the hierarchy. Errors when the mesh has no faces.
    pub fn new(mesh: &Mesh) -> Result<Self> {
        if mesh.faces.is_empty() {
            return Err(Error::invalid(
                "closest-point mesh",
                "the mesh has no faces to query",
            ));
        }
        let n = mesh.face_count();
        let centroids: Vec<Vec3> = (0..n)
            .map(|f| {
                let [a, b, c] = mesh.triangle(f);
                (a + b + c) / 3.0
            })
            .collect();
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut nodes = Vec::with_capacity(2 * n / LEAF_SIZE + 1);
        build(&mut nodes, &mut order, 0, &centroids);
        let mut bvh = Self {
            nodes,
            tris: vec![[Vec3::ZERO; 3]; n],
            face_ids: order,
            faces: mesh.faces.clone(),
            vertex_count: mesh.vertex_count(),
        };
        bvh.refit(&mesh.positions)?;
        Ok(bvh)
    }

    /// Updates the triangles and boxes for new vertex positions (same connectivity), keeping the
    /// tree topology: O(faces), far cheaper than a rebuild, and exact (only query speed degrades if
    /// the motion is large).
    pub fn refit(&mut self, positions: &[Vec3]) -> Result<()> {
        if positions.len() != self.vertex_count {
            return Err(Error::invalid(
                "closest-point refit",
                format!(
                    "expected {} positions, got {}",
                    self.vertex_count,
                    positions.len()
                ),
            ));
        }
        for (slot, &f) in self.face_ids.iter().enumerate() {
            let [a, b, c] = self.faces[f as usize];
            self.tris[slot] = [
                positions[a as usize],
                positions[b as usize],
                positions[c as usize],
            ];
        }
        for i in (0..self.nodes.len()).rev() {
            let node = self.nodes[i];
            let (min, max) = if node.count > 0 {
                let r = node.index as usize..(node.index + node.count) as usize;
                self.tris[r].iter().flatten().fold(
                    (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
                    |(lo, hi), &p| (lo.min(p), hi.max(p)),
                )
            } else {
                let l = self.nodes[i + 1];
                let r = self.nodes[node.index as usize];
                (l.min.min(r.min), l.max.max(r.max))
            };
            self.nodes[i].min = min;
            self.nodes[i].max = max;
        }
        Ok(())
    }

    /// Number of faces indexed.
    pub fn face_count(&self) -> usize {
        self.tris.len()
    }

    /// The exact closest point of the mesh to `p`; `None` only when `p` is not finite.
    pub fn closest_point(&self, p: Vec3) -> Option<ClosestPoint> {
        self.search(p, f32::INFINITY)
    }

    /// The closest point if it lies within `max_distance` of `p` (inclusive), else `None`
    /// (also for a non-finite `p`).
    pub fn closest_point_within(&self, p: Vec3, max_distance: f32) -> Option<ClosestPoint> {
        self.search(p, max_distance * max_distance)
    }

    /// [`Self::closest_point`] for many queries in parallel; errors naming the first non-finite
    /// query.
    pub fn closest_points(&self, queries: &[Vec3]) -> Result<Vec<ClosestPoint>> {
        check_finite(queries)?;
        Ok(queries
            .par_iter()
            .with_min_len(64)
            .map(|&p| {
                self.search(p, f32::INFINITY)
                    .expect("finite queries always have a closest point on a non-empty mesh")
            })
            .collect())
    }

    /// [`Self::closest_point_within`] for many queries in parallel; errors naming the first
    /// non-finite query.
    pub fn closest_points_within(
        &self,
        queries: &[Vec3],
        max_distance: f32,
    ) -> Result<Vec<Option<ClosestPoint>>> {
        check_finite(queries)?;
        Ok(queries
            .par_iter()
            .with_min_len(64)
            .map(|&p| self.closest_point_within(p, max_distance))
            .collect())
    }

    fn search(&self, p: Vec3, max_d2: f32) -> Option<ClosestPoint> {
        if !p.is_finite() {
            return None;
        }
        let mut best_d2 = max_d2;
        let mut best: Option<(usize, Vec3, [f32; 3])> = None;
        // Stack of (node, squared box distance at push time).
        let mut stack = [(0u32, 0.0f32); 64];
        let mut top = 0usize;
        let d_root = self.nodes[0].distance_squared(p);
        if d_root <= best_d2 {
            stack[0] = (0, d_root);
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let (ni, d_node) = stack[top];
            if d_node > best_d2 {
                continue;
            }
            let node = &self.nodes[ni as usize];
            if node.count > 0 {
                let start = node.index as usize;
                for slot in start..start + node.count as usize {
                    let [a, b, c] = self.tris[slot];
                    let (q, bary) = closest_point_on_triangle(p, a, b, c);
                    let d2 = q.distance_squared(p);
                    if d2 < best_d2 || (best.is_none() && d2 <= best_d2) {
                        best_d2 = d2;
                        best = Some((slot, q, bary));
                    }
                }
            } else {
                let li = ni as usize + 1;
                let ri = node.index as usize;
                let dl = self.nodes[li].distance_squared(p);
                let dr = self.nodes[ri].distance_squared(p);
                // Push the farther child first so the nearer one is searched first.
                let (near, dn, far, df) = if dl <= dr {
                    (li, dl, ri, dr)
                } else {
                    (ri, dr, li, dl)
                };
                if df <= best_d2 {
                    stack[top] = (far as u32, df);
                    top += 1;
                }
                if dn <= best_d2 {
                    stack[top] = (near as u32, dn);
                    top += 1;
                }
            }
        }
        best.map(|(slot, point, bary)| ClosestPoint {
            face: self.face_ids[slot],
            bary,
            point,
            distance: best_d2.sqrt(),
        })
    }
}

impl TriangleBvh {
    /// Whether the ray `origin + t·dir` meets a triangle (either side) at some `t` in
    /// `(t_min, t_max]`: an any-hit query (slab test on the boxes, Möller–Trumbore on the
    /// triangles, [`ray_triangle`]). `dir` need not be unit (then `t` is in units of `|dir|`).
    pub fn ray_hits(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        if !(origin.is_finite() && dir.is_finite()) || dir == Vec3::ZERO {
            return false;
        }
        // No zero components, so the slab distances are never 0 · ∞.
        let safe = Vec3::select(dir.abs().cmplt(Vec3::splat(1e-20)), Vec3::splat(1e-20), dir);
        let inv = safe.recip();
        let enters = |node: &Node| {
            let a = (node.min - origin) * inv;
            let b = (node.max - origin) * inv;
            let near = a.min(b).max_element();
            let far = a.max(b).min_element();
            near <= far && far > t_min && near <= t_max
        };
        let mut stack = [0u32; 64];
        let mut top = 0usize;
        if enters(&self.nodes[0]) {
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            if node.count > 0 {
                let start = node.index as usize;
                if self.tris[start..start + node.count as usize]
                    .iter()
                    .any(|t| ray_triangle(origin, dir, t).is_some_and(|d| d > t_min && d <= t_max))
                {
                    return true;
                }
            } else {
                let (li, ri) = (stack[top] as usize + 1, node.index as usize);
                for child in [li, ri] {
                    if enters(&self.nodes[child]) {
                        stack[top] = child as u32;
                        top += 1;
                    }
                }
            }
        }
        false
    }
}

/// The ray parameter `t` at which `origin + t·dir` meets triangle `t` (either side), if it does
/// (Möller–Trumbore; `None` for a ray parallel to the triangle's plane).
pub fn ray_triangle(origin: Vec3, dir: Vec3, t: &[Vec3; 3]) -> Option<f32> {
    let e1 = t[1] - t[0];
    let e2 = t[2] - t[0];
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - t[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some(e2.dot(q) * inv)
}

/// Recursively builds nodes for `order` (triangle ids, reordered in place into leaf order);
/// `offset` is the slot of `order[0]` in the full array. Returns the node index.
fn build(nodes: &mut Vec<Node>, order: &mut [u32], offset: usize, centroids: &[Vec3]) -> usize {
    let me = nodes.len();
    nodes.push(Node {
        min: Vec3::ZERO,
        max: Vec3::ZERO,
        index: offset as u32,
        count: order.len() as u32,
    });
    if order.len() <= LEAF_SIZE {
        return me;
    }
    let (lo, hi) = order.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &f| (lo.min(centroids[f as usize]), hi.max(centroids[f as usize])),
    );
    let ext = hi - lo;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |&a, &b| {
        centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
    });
    let (left, right) = order.split_at_mut(mid);
    build(nodes, left, offset, centroids);
    let r = build(nodes, right, offset + mid, centroids);
    nodes[me].index = r as u32;
    nodes[me].count = 0;
    me
}
