//! Train/test camera splits.
//!
//! "Evenly distributed" training views (PICA §5: 25 evenly distributed ActorsHQ cameras) are
//! chosen by farthest-point sampling on viewing directions: every camera centre `c_i` gives the
//! unit direction `d_i = (c_i − c̄)/|c_i − c̄|` from the rig centre `c̄` (the mean of the centres);
//! the distance between two cameras is the angle `acos(d_i·d_j)`. The first pick is the first
//! candidate; each further pick is the candidate whose smallest angle to the picks so far is
//! largest (ties: the earlier candidate). The result is deterministic and depends only on the
//! camera centres and their order.

use glam::DVec3;

/// The official ActorsHQ `siggraph_test` cameras as 0-based calibration row indices (humanrf
/// `actorshq/evaluation/presets.py`): 13 landscape cameras and the portrait camera 126.
pub const SIGGRAPH_TEST_CAMERAS: [usize; 14] =
    [0, 13, 24, 30, 43, 57, 63, 64, 70, 84, 97, 103, 114, 126];

/// The angle (radians) between two unit vectors, robust near 0 and π.
pub fn angle_between(a: DVec3, b: DVec3) -> f64 {
    a.cross(b).length().atan2(a.dot(b))
}

/// Unit directions from the mean of `centers` to each centre (zero for a centre at the mean).
pub fn view_directions(centers: &[DVec3]) -> Vec<DVec3> {
    if centers.is_empty() {
        return Vec::new();
    }
    let mean = centers.iter().copied().sum::<DVec3>() / centers.len() as f64;
    centers
        .iter()
        .map(|&c| (c - mean).normalize_or_zero())
        .collect()
}

/// Farthest-point sampling of `count` cameras (positions into `centers`, returned sorted).
/// `count ≥ centers.len()` returns every position.
pub fn farthest_point_views(centers: &[DVec3], count: usize) -> Vec<usize> {
    let n = centers.len();
    if count >= n {
        return (0..n).collect();
    }
    if count == 0 {
        return Vec::new();
    }
    let dirs = view_directions(centers);
    let mut picked = vec![0usize];
    let mut nearest: Vec<f64> = dirs.iter().map(|&d| angle_between(d, dirs[0])).collect();
    while picked.len() < count {
        let mut best = None::<(usize, f64)>;
        for (i, &a) in nearest.iter().enumerate() {
            if picked.contains(&i) {
                continue;
            }
            if best.is_none_or(|(_, b)| a > b) {
                best = Some((i, a));
            }
        }
        let (next, _) = best.expect("count < n leaves a candidate");
        picked.push(next);
        for (i, m) in nearest.iter_mut().enumerate() {
            *m = m.min(angle_between(dirs[i], dirs[next]));
        }
    }
    picked.sort_unstable();
    picked
}

/// The smallest pairwise angle between the view directions of the cameras at `positions`
/// (`+∞` for fewer than two); directions are taken relative to the mean of *all* `centers`.
pub fn min_pairwise_angle(centers: &[DVec3], positions: &[usize]) -> f64 {
    let dirs = view_directions(centers);
    let mut best = f64::INFINITY;
    for (k, &i) in positions.iter().enumerate() {
        for &j in &positions[k + 1..] {
            best = best.min(angle_between(dirs[i], dirs[j]));
        }
    }
    best
}
