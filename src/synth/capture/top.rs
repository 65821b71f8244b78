//! A procedural sleeveless top (a tank-top tube) fitted to the body's rest torso.
//!
//! The top is a fitted tube ([`super::tube`]) from `y_top = y_armpit − top_below_armpits` down
//! to the hem `y_hem = y_hips − hem_below_hips` (metres; `y_hips` the mean rest height of the
//! hip joints). The armpit level `y_armpit` is where the arms leave the torso: the lowest
//! rest-body vertex of a face that joins an arm vertex to a non-arm vertex, an arm vertex being
//! one weighted ≥ ½ to the shoulder joints and their descendants (elbows, wrists, hands,
//! fingers), which makes it independent of the rest pose's arm angle. The tube is fitted to
//! the body surface without the arm vertices (faces of non-arm vertices: torso, hips and upper
//! legs), so its radius is the torso's widest reach above each ring plus `clearance` (and
//! `top_flare · k/rows`, 0 by default): it clears the rest torso, hangs straight from the
//! chest to the hem, and is pinned along its top edge by `[cloth] pin_top`.
//!
//! Use: `pica synth --config configs/synth-demo.toml --set garment.kind=\"top\" --out DIR`.

use super::config::GarmentConfig;
use super::tube::{TubeShape, fitted_tube, surface_samples};
use crate::body::BodyModel;
use crate::geometry::ObjMesh;
use crate::synth::motion::rig::{Role, Skeleton};
use crate::{Error, Result};

/// The heights of the top of `config` on `body`: `(armpit, top edge, hem)`, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopHeights {
    pub armpit: f32,
    pub top: f32,
    pub hem: f32,
}

/// Per body vertex: weighted ≥ ½ to the arm chains (both shoulder joints and all their
/// descendants in the skeleton).
pub fn arm_vertices(body: &BodyModel) -> Result<Vec<bool>> {
    let skel = Skeleton::resolve(body)?;
    let nj = body.joint_count();
    let mut in_arm = vec![false; nj];
    in_arm[skel.joint(Role::LeftShoulder)] = true;
    in_arm[skel.joint(Role::RightShoulder)] = true;
    // Parents precede children, so one forward pass marks every descendant.
    for j in 0..nj {
        let p = body.parents[j];
        if p >= 0 && (p as usize) < nj && in_arm[p as usize] {
            in_arm[j] = true;
        }
    }
    Ok((0..body.vertex_count())
        .map(|v| {
            (0..nj)
                .filter(|&j| in_arm[j])
                .map(|j| body.weights[[v, j]])
                .sum::<f32>()
                >= 0.5
        })
        .collect())
}

/// The armpit level, top edge and hem of the top (module docs).
pub fn top_heights(body: &BodyModel, config: &GarmentConfig, arm: &[bool]) -> Result<TopHeights> {
    let skel = Skeleton::resolve(body)?;
    let hips = 0.5 * (skel.rest(Role::LeftHip).y + skel.rest(Role::RightHip).y) as f32;
    let armpit = body
        .faces
        .iter()
        .filter(|f| {
            let n = f.iter().filter(|&&v| arm[v as usize]).count();
            n > 0 && n < 3
        })
        .flat_map(|f| f.iter().map(|&v| body.v_template[[v as usize, 1]]))
        .fold(f32::INFINITY, f32::min);
    if !armpit.is_finite() {
        return Err(Error::invalid(
            "sleeveless top",
            "the body has no faces joining arm and torso vertices (no armpit level)",
        ));
    }
    let top = armpit - config.top_below_armpits as f32;
    let hem = hips - config.hem_below_hips as f32;
    if top.partial_cmp(&hem) != Some(std::cmp::Ordering::Greater) {
        return Err(Error::invalid(
            "sleeveless top",
            format!("the top edge ({top:.3} m) must lie above the hem ({hem:.3} m)"),
        ));
    }
    Ok(TopHeights { armpit, top, hem })
}

/// Builds the sleeveless top of `config` for `body` (module docs), fitted to its template and
/// rest joints: pass the subject's shaped model ([`BodyModel::shaped`]) for a shaped body.
pub fn sleeveless_top(body: &BodyModel, config: &GarmentConfig) -> Result<ObjMesh> {
    let arm = arm_vertices(body)?;
    let h = top_heights(body, config, &arm)?;
    let torso: Vec<bool> = arm.iter().map(|&a| !a).collect();
    let shape = TubeShape::for_garment(config, h.top, h.hem, config.top_flare);
    fitted_tube(
        surface_samples(body, &torso),
        &shape,
        "sleeveless top",
        "torso vertices",
        "top edge",
        "sleeveless-top",
    )
}
