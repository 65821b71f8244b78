//! Host forward kinematics (f64) and floor contact: where the feet are for a pose, and the
//! vertical translation that keeps the lowest sole point on the floor.
//!
//! `G_0 = (R_0, J_0)`, `G_k = G_p · (r_k, J_k − J_p)`; a vertex skins as
//! `v' = Σ_k w_vk (R_k (v − J_k) + p_k)` (linear blend skinning without pose correctives, the
//! same chain as [`crate::body::rigid_transforms`]).

use super::rig::{Role, Skeleton};
use crate::body::BodyModel;
use glam::{DQuat, DVec3};

/// Soft-minimum temperature between the two feet (metres): the hand-over of the contact from
/// one foot to the other is smoothed over a few millimetres of height difference, and the
/// grounded soles sink at most `T ln 2` below the rest floor (never float above it).
pub const CONTACT_TEMPERATURE: f64 = 0.008;
/// Sole vertices: rest height within this of the lowest foot vertex (metres).
pub const SOLE_BAND: f64 = 0.03;
/// A vertex belongs to a foot when its skinning weight on ankle + toe joints reaches this.
pub const FOOT_WEIGHT: f64 = 0.5;

/// World rotation and position of every joint for per-joint local rotations `local` (root first).
pub fn forward_kinematics(skel: &Skeleton, local: &[DQuat]) -> Vec<(DQuat, DVec3)> {
    let mut out: Vec<(DQuat, DVec3)> = Vec::with_capacity(local.len());
    for (k, &r) in local.iter().enumerate() {
        let p = skel.parents[k];
        if p < 0 {
            out.push((r, skel.rest_joints[k]));
        } else {
            let (rp, pp) = out[p as usize];
            out.push((
                rp * r,
                pp + rp * (skel.rest_joints[k] - skel.rest_joints[p as usize]),
            ));
        }
    }
    out
}

/// The sole of both feet: rest positions and skinning weights of the vertices that touch the
/// floor in the rest pose.
#[derive(Debug, Clone)]
pub struct Soles {
    points: Vec<DVec3>,
    /// Sparse weights per point: (joint, weight).
    weights: Vec<Vec<(usize, f64)>>,
    /// Which foot each point belongs to (0 left, 1 right).
    side: Vec<usize>,
    rest_contact: f64,
}

impl Soles {
    /// Picks the sole vertices of `model` (see [`SOLE_BAND`], [`FOOT_WEIGHT`]).
    pub fn new(model: &BodyModel, skel: &Skeleton) -> Self {
        let feet = [
            Role::LeftAnkle,
            Role::LeftFoot,
            Role::RightAnkle,
            Role::RightFoot,
        ]
        .map(|r| skel.joint(r));
        let left_weight =
            |v: usize| (model.weights[[v, feet[0]]] + model.weights[[v, feet[1]]]) as f64;
        let foot_verts: Vec<usize> = (0..model.vertex_count())
            .filter(|&v| {
                feet.iter()
                    .map(|&j| model.weights[[v, j]] as f64)
                    .sum::<f64>()
                    >= FOOT_WEIGHT
            })
            .collect();
        // A body without weighted feet falls back to every vertex (still a valid floor).
        let candidates: Vec<usize> = if foot_verts.is_empty() {
            (0..model.vertex_count()).collect()
        } else {
            foot_verts
        };
        let y = |v: usize| model.v_template[[v, 1]] as f64;
        let lowest = candidates
            .iter()
            .map(|&v| y(v))
            .fold(f64::INFINITY, f64::min);
        let mut points = Vec::new();
        let mut weights = Vec::new();
        let mut side = Vec::new();
        for &v in &candidates {
            if y(v) <= lowest + SOLE_BAND {
                side.push(if left_weight(v) >= 0.5 * FOOT_WEIGHT {
                    0
                } else {
                    1
                });
                let r = model.v_template.row(v);
                points.push(DVec3::new(r[0] as f64, r[1] as f64, r[2] as f64));
                weights.push(
                    model
                        .weights
                        .row(v)
                        .iter()
                        .enumerate()
                        .filter(|(_, w)| **w != 0.0)
                        .map(|(j, &w)| (j, w as f64))
                        .collect(),
                );
            }
        }
        let mut soles = Soles {
            points,
            weights,
            side,
            rest_contact: 0.0,
        };
        // The rest reference goes through the same arithmetic as a posed frame, so the rest
        // pose lifts by exactly 0.
        let rest_fk = forward_kinematics(skel, &vec![DQuat::IDENTITY; skel.joint_count()]);
        soles.rest_contact = soles.contact(&soles.posed(skel, &rest_fk));
        soles
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Posed sole points for joint transforms `fk` (from [`forward_kinematics`]).
    pub fn posed(&self, skel: &Skeleton, fk: &[(DQuat, DVec3)]) -> Vec<DVec3> {
        self.points
            .iter()
            .zip(&self.weights)
            .map(|(&v, ws)| {
                ws.iter()
                    .map(|&(j, w)| w * (fk[j].0 * (v - skel.rest_joints[j]) + fk[j].1))
                    .sum()
            })
            .collect()
    }

    /// Contact height of posed sole points: the soft minimum over the two feet of each foot's
    /// lowest point, `softmin(min_left, min_right)`.
    fn contact(&self, posed: &[DVec3]) -> f64 {
        let mut low = [f64::INFINITY; 2];
        for (p, &s) in posed.iter().zip(&self.side) {
            low[s] = low[s].min(p.y);
        }
        soft_min(low.into_iter().filter(|y| y.is_finite()))
    }

    /// Vertical translation that puts the posed soles' contact height where the rest soles' is:
    /// `Δy = contact(rest) − contact(posed)`; exactly 0 for the rest pose.
    pub fn lift(&self, skel: &Skeleton, fk: &[(DQuat, DVec3)]) -> f64 {
        self.rest_contact - self.contact(&self.posed(skel, fk))
    }
}

/// `−T ln Σ exp(−y_i / T)`, computed stably: a C∞ lower bound of `min y_i` within `T ln n`.
pub fn soft_min(ys: impl Iterator<Item = f64> + Clone) -> f64 {
    let m = ys.clone().fold(f64::INFINITY, f64::min);
    if !m.is_finite() {
        return 0.0;
    }
    let s: f64 = ys.map(|y| (-(y - m) / CONTACT_TEMPERATURE).exp()).sum();
    m - CONTACT_TEMPERATURE * s.ln()
}
