//! Closest points on a triangle mesh: the point–triangle query (Ericson, *Real-Time Collision
//! Detection* §5.1.5) and a bounding-volume hierarchy over the body's triangles. Private stand-in
//! until `pica::geometry`'s BVH lands.

use glam::DVec3;

/// The closest point on triangle `(a, b, c)` to `p`, and its barycentric coordinates.
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> (DVec3, [f64; 3]) {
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
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (a + ab * v + ac * w, [1.0 - v - w, v, w])
}

#[derive(Debug, Clone, Copy)]
struct Aabb {
    min: DVec3,
    max: DVec3,
}

impl Aabb {
    fn empty() -> Self {
        Self {
            min: DVec3::splat(f64::INFINITY),
            max: DVec3::splat(f64::NEG_INFINITY),
        }
    }
    fn grow(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    fn distance_squared(&self, p: DVec3) -> f64 {
        let d = (self.min - p).max(p - self.max).max(DVec3::ZERO);
        d.length_squared()
    }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Aabb,
    /// Leaf: `count > 0`, triangles `first..first+count` of `order`; inner: children `first`, `first+1`.
    first: usize,
    count: usize,
}

/// The result of a closest-point query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    pub face: usize,
    pub point: DVec3,
    pub barycentric: [f64; 3],
    pub distance: f64,
}

/// A bounding-volume hierarchy (median split on the longest axis, leaves of ≤ 4 triangles).
#[derive(Debug, Clone)]
pub struct TriangleBvh {
    nodes: Vec<Node>,
    order: Vec<usize>,
    triangles: Vec<[DVec3; 3]>,
}

const LEAF_SIZE: usize = 4;

impl TriangleBvh {
    /// Builds the hierarchy over `faces` of `positions`.
    pub fn new(positions: &[DVec3], faces: &[[usize; 3]]) -> Self {
        let triangles: Vec<[DVec3; 3]> = faces
            .iter()
            .map(|f| [positions[f[0]], positions[f[1]], positions[f[2]]])
            .collect();
        let centroids: Vec<DVec3> = triangles
            .iter()
            .map(|t| (t[0] + t[1] + t[2]) / 3.0)
            .collect();
        let mut order: Vec<usize> = (0..triangles.len()).collect();
        let mut nodes = Vec::with_capacity(2 * triangles.len() / LEAF_SIZE + 1);
        nodes.push(Node {
            bounds: Aabb::empty(),
            first: 0,
            count: 0,
        });
        // Iterative build: (node index, range start, range end).
        let mut stack = vec![(0usize, 0usize, triangles.len())];
        while let Some((ni, start, end)) = stack.pop() {
            let mut bounds = Aabb::empty();
            for &t in &order[start..end] {
                for p in triangles[t] {
                    bounds.grow(p);
                }
            }
            nodes[ni].bounds = bounds;
            if end - start <= LEAF_SIZE {
                nodes[ni].first = start;
                nodes[ni].count = end - start;
                continue;
            }
            let extent = bounds.max - bounds.min;
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            let mid = (start + end) / 2;
            order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
                centroids[a][axis].total_cmp(&centroids[b][axis])
            });
            let left = nodes.len();
            for _ in 0..2 {
                nodes.push(Node {
                    bounds: Aabb::empty(),
                    first: 0,
                    count: 0,
                });
            }
            nodes[ni].first = left;
            stack.push((left, start, mid));
            stack.push((left + 1, mid, end));
        }
        Self {
            nodes,
            order,
            triangles,
        }
    }

    /// The closest surface point to `p` within `max_distance`, if any.
    pub fn closest(&self, p: DVec3, max_distance: f64) -> Option<SurfacePoint> {
        if self.triangles.is_empty() {
            return None;
        }
        let mut best_d2 = max_distance * max_distance;
        let mut best: Option<SurfacePoint> = None;
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let node = self.nodes[ni];
            if node.bounds.distance_squared(p) > best_d2 {
                continue;
            }
            if node.count > 0 {
                for &t in &self.order[node.first..node.first + node.count] {
                    let [a, b, c] = self.triangles[t];
                    let (q, bary) = closest_point_on_triangle(p, a, b, c);
                    let d2 = (q - p).length_squared();
                    if d2 <= best_d2 {
                        best_d2 = d2;
                        best = Some(SurfacePoint {
                            face: t,
                            point: q,
                            barycentric: bary,
                            distance: d2.sqrt(),
                        });
                    }
                }
            } else {
                let (l, r) = (node.first, node.first + 1);
                let dl = self.nodes[l].bounds.distance_squared(p);
                let dr = self.nodes[r].bounds.distance_squared(p);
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
