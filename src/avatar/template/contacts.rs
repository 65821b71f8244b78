//! Touching limbs in a frame, from the body pose: where they touch, the visual hull fuses them
//! (Animatable Gaussians' users hit exactly this with a template frame whose arms rest on the
//! hips).

use crate::geometry::{Mesh, PointTree};
use crate::{Error, Result};
use ndarray::Array2;
use serde::Serialize;
use std::collections::BTreeMap;

/// Body parts (named by the dominant joints of the two sides) that touch in the frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimbContact {
    /// Dominant joints of the two sides, sorted.
    pub joints: [String; 2],
    /// Vertex pairs in contact.
    pub pairs: usize,
    /// Closest posed distance over those pairs (metres).
    pub min_distance: f32,
}

/// Pairs of body vertices closer than `contact_distance` in `posed` but at least
/// `rest_distance` apart in `rest` (the same vertices at the rest pose): surfaces that the pose
/// brought together (an arm on the hip, the knees), as opposed to neighbours on the surface.
/// Grouped by the two vertices' dominant joints (`weights` row argmax, named by `joint_names`
/// when it has one name per joint), most pairs first.
pub fn limb_contacts(
    posed: &Mesh,
    rest: &Mesh,
    weights: &Array2<f32>,
    joint_names: &[String],
    contact_distance: f32,
    rest_distance: f32,
) -> Result<Vec<LimbContact>> {
    let n = posed.vertex_count();
    if rest.vertex_count() != n || weights.nrows() != n {
        return Err(Error::invalid(
            "limb contacts",
            format!(
                "{n} posed vertices, {} rest vertices, {} weight rows",
                rest.vertex_count(),
                weights.nrows()
            ),
        ));
    }
    let name = |k: usize| {
        if joint_names.len() == weights.ncols() {
            joint_names[k].clone()
        } else {
            format!("joint {k}")
        }
    };
    let dominant: Vec<usize> = (0..n)
        .map(|v| {
            let row = weights.row(v);
            (0..row.len())
                .max_by(|&a, &b| row[a].total_cmp(&row[b]))
                .unwrap_or(0)
        })
        .collect();
    let tree = PointTree::new(&posed.positions)?;
    let mut groups: BTreeMap<(usize, usize), (usize, f32)> = BTreeMap::new();
    for v in 0..n {
        for m in tree.within(posed.positions[v], contact_distance) {
            let u = m.index as usize;
            if u <= v || rest.positions[u].distance(rest.positions[v]) < rest_distance {
                continue;
            }
            let key = (dominant[v].min(dominant[u]), dominant[v].max(dominant[u]));
            let entry = groups.entry(key).or_insert((0, f32::INFINITY));
            entry.0 += 1;
            entry.1 = entry.1.min(m.distance);
        }
    }
    let mut contacts: Vec<LimbContact> = groups
        .into_iter()
        .map(|((a, b), (pairs, d))| {
            let (na, nb) = (name(a), name(b));
            LimbContact {
                joints: if na <= nb { [na, nb] } else { [nb, na] },
                pairs,
                min_distance: d,
            }
        })
        .collect();
    contacts.sort_by(|a, b| b.pairs.cmp(&a.pairs).then(a.joints.cmp(&b.joints)));
    Ok(contacts)
}
