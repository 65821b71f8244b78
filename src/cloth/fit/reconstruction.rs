//! The reconstructed clothing motion of a trained avatar as the fit's sequence
//! (`pica cloth fit --run`): `p^r_t` is the avatar's clothing mesh posed for training frame `t`
//! by PICA's eq. dfm (LBS of the canonical mesh plus the non-rigid deformer), the body posed
//! from the trained body parameters, the rest state the trained canonical clothing mesh (or,
//! with `fit.rest = "first-frame"`, the reconstruction's first frame, [`RestShape`]).
//! Pinned: by `fit.pin_rule` ([`crate::cloth::pins::PinRule`]), the canonical vertices within
//! `pin_top` of its highest (default) or its top boundary loop and the vertices within
//! `pin_top` of it, as `pica animate --pin-rule`.

use crate::cloth::Material;
use crate::cloth::eval::{BodySequence, EvalSequence, cloth_edges};
use crate::cloth::fit::config::RestShape;
use crate::cloth::pins::{PinRule, pinned_vertices_skinned};
use crate::geometry::tensor_points;
use crate::train::run::LoadedRun;
use crate::{Error, Result};
use glam::DVec3;
use serde::Serialize;

/// The avatar's clothing motion over its training frames.
#[derive(Debug, Clone)]
pub struct ReconstructedMotion {
    pub sequence: EvalSequence,
    /// The capture frame number of each sequence frame (steps are scored only where frames
    /// are consecutive).
    pub frame_numbers: Vec<u32>,
    /// The rule that chose the pins ([`crate::cloth::pins::pinned_vertices`]).
    pub pin_rule: PinRule,
}

/// Edge strain of a cloth motion against its rest mesh, `ε_e = ‖x_a − x_b‖ / ‖x̄_a − x̄_b‖ − 1`
/// over every unique edge of every frame: what a skinned reconstruction asks of a simulator
/// that starts at rest. Cloth resists stretching hard (μ ≈ 10⁴–10⁵ Pa), so a reconstruction
/// that stretches its edges by several per cent is far from any state the solver would reach.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EdgeStrain {
    /// Mean of `ε_e` (positive: stretched on average).
    pub mean: f64,
    /// Mean, 95th percentile and maximum of `|ε_e|`.
    pub mean_abs: f64,
    pub p95_abs: f64,
    pub max_abs: f64,
    /// Edges × frames measured.
    pub samples: usize,
}

/// [`EdgeStrain`] of `sequence`'s frames against its rest positions. Errors for an empty
/// sequence or a frame whose vertex count differs from the rest's.
pub fn edge_strain(sequence: &EvalSequence) -> Result<EdgeStrain> {
    let rest = &sequence.rest;
    let edges = cloth_edges(&sequence.cloth_faces);
    if edges.is_empty() || sequence.cloth.is_empty() {
        return Err(Error::invalid(
            "cloth sequence",
            "it has no edges or no frames to measure the strain of",
        ));
    }
    if let Some(&[a, b]) = edges.iter().find(|e| e[1] >= rest.len()) {
        return Err(Error::invalid(
            "cloth sequence",
            format!(
                "edge ({a}, {b}) indexes past its {} rest vertices",
                rest.len()
            ),
        ));
    }
    let mut strains = Vec::with_capacity(edges.len() * sequence.cloth.len());
    for (t, frame) in sequence.cloth.iter().enumerate() {
        if frame.len() != rest.len() {
            return Err(Error::invalid(
                "cloth sequence",
                format!(
                    "frame {t} has {} vertices, the rest mesh {}",
                    frame.len(),
                    rest.len()
                ),
            ));
        }
        strains.extend(edges.iter().map(|&[a, b]| {
            (frame[a] - frame[b]).length() / (rest[a] - rest[b]).length().max(1e-12) - 1.0
        }));
    }
    let n = strains.len();
    let mean = strains.iter().sum::<f64>() / n as f64;
    let mut abs: Vec<f64> = strains.iter().map(|e| e.abs()).collect();
    abs.sort_unstable_by(f64::total_cmp);
    Ok(EdgeStrain {
        mean,
        mean_abs: abs.iter().sum::<f64>() / n as f64,
        p95_abs: abs[((n - 1) as f64 * 0.95).round() as usize],
        max_abs: abs[n - 1],
        samples: n,
    })
}

/// How far and how unevenly a cloth motion moves per frame: the RMS over vertices and frames of
/// the step `x_{t+1} − x_t` and of the second difference `x_{t+1} − 2x_t + x_{t−1}` (the
/// acceleration times Δt², what the one-step forward model must produce), over consecutive
/// frames only. A reconstruction whose second difference is many times the true garment's
/// jitters from frame to frame, which no choice of ρ explains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MotionScale {
    /// RMS of `‖x_{t+1} − x_t‖`, m.
    pub step_rms: f64,
    /// RMS of `‖x_{t+1} − 2x_t + x_{t−1}‖`, m.
    pub second_difference_rms: f64,
    /// Consecutive frame pairs and triples measured.
    pub steps: usize,
    pub triples: usize,
}

/// One capture frame number per frame of a motion.
fn check_frame_numbers(numbers: &[u32], frames: usize) -> Result<()> {
    if numbers.len() == frames {
        return Ok(());
    }
    Err(Error::invalid(
        "cloth motion",
        format!("{} frame numbers for {frames} frames", numbers.len()),
    ))
}

/// [`MotionScale`] of `frames[t][v]`; `numbers` (capture frame numbers, one per frame) limits
/// it to consecutive frames (`None`: every frame follows the one before). Errors when frames
/// differ in vertex count or there are no two consecutive frames.
pub fn motion_scale(frames: &[Vec<DVec3>], numbers: Option<&[u32]>) -> Result<MotionScale> {
    if let Some(n) = numbers {
        check_frame_numbers(n, frames.len())?;
    }
    let follows = |t: usize| numbers.is_none_or(|n| n[t] == n[t - 1] + 1);
    let (mut step, mut second, mut steps, mut triples) = (0.0, 0.0, 0usize, 0usize);
    let mut count = (0usize, 0usize);
    for t in 1..frames.len() {
        if frames[t].len() != frames[0].len() {
            return Err(Error::invalid(
                "cloth motion",
                format!(
                    "frame {t} has {} vertices, frame 0 {}",
                    frames[t].len(),
                    frames[0].len()
                ),
            ));
        }
        if !follows(t) {
            continue;
        }
        steps += 1;
        for (a, b) in frames[t].iter().zip(&frames[t - 1]) {
            step += (*a - *b).length_squared();
        }
        count.0 += frames[t].len();
        if t >= 2 && follows(t - 1) {
            triples += 1;
            for ((a, b), c) in frames[t].iter().zip(&frames[t - 1]).zip(&frames[t - 2]) {
                second += (*a - 2.0 * *b + *c).length_squared();
            }
            count.1 += frames[t].len();
        }
    }
    if steps == 0 || count.0 == 0 {
        return Err(Error::invalid(
            "cloth motion",
            "two consecutive frames with vertices (none to measure the motion of)",
        ));
    }
    Ok(MotionScale {
        step_rms: (step / count.0 as f64).sqrt(),
        second_difference_rms: if count.1 > 0 {
            (second / count.1 as f64).sqrt()
        } else {
            0.0
        },
        steps,
        triples,
    })
}

/// Smooths `frames[t][v]` in time with a Gaussian of `sigma` frames (truncated at 3σ and
/// renormalised, so a run's ends are not pulled towards zero), within each run of consecutive
/// frame `numbers` (a gap starts a new run). A per-frame reconstruction jitters (each training
/// frame has its own latent code and body parameters); the one-step forward model must then
/// explain noise as acceleration. Errors for mismatched lengths or a negative or non-finite
/// `sigma`.
pub fn smooth_motion(frames: &mut [Vec<DVec3>], numbers: &[u32], sigma: f64) -> Result<()> {
    if !(sigma >= 0.0 && sigma.is_finite()) {
        return Err(Error::invalid(
            "fit.smooth",
            format!("a finite non-negative number of frames, got {sigma}"),
        ));
    }
    check_frame_numbers(numbers, frames.len())?;
    if sigma == 0.0 || frames.is_empty() {
        return Ok(());
    }
    let reach = (3.0 * sigma).ceil() as usize;
    let weight = |d: usize| (-0.5 * (d as f64 / sigma).powi(2)).exp();
    let mut start = 0;
    while start < frames.len() {
        let mut end = start + 1;
        while end < frames.len() && numbers[end] == numbers[end - 1] + 1 {
            end += 1;
        }
        let run: Vec<Vec<DVec3>> = frames[start..end].to_vec();
        for (i, out) in frames[start..end].iter_mut().enumerate() {
            let (lo, hi) = (i.saturating_sub(reach), (i + reach).min(run.len() - 1));
            let total: f64 = (lo..=hi).map(|j| weight(i.abs_diff(j))).sum();
            for (v, p) in out.iter_mut().enumerate() {
                *p = (lo..=hi)
                    .map(|j| run[j][v] * weight(i.abs_diff(j)))
                    .fold(DVec3::ZERO, |a, b| a + b)
                    / total;
            }
        }
        start = end;
    }
    Ok(())
}

fn points(p: &[glam::Vec3]) -> Vec<DVec3> {
    p.iter().map(|v| v.as_dvec3()).collect()
}

/// Poses `run`'s avatar at every training frame. `reference` is recorded as the sequence's
/// material (a synthetic capture's ground truth, for the comparison); `rest` chooses the
/// sequence's rest positions (the canonical mesh, or frame `first_frame − 1`, the state the
/// first scored step starts from). Errors for a run without a clothing layer, or a first
/// frame past the sequence.
pub fn reconstructed_motion(
    run: &LoadedRun,
    pin_top: f64,
    pin_rule: PinRule,
    rest: RestShape,
    first_frame: usize,
    reference: Option<Material>,
    smooth: f64,
) -> Result<ReconstructedMotion> {
    let avatar = &run.avatar;
    let layer = avatar.clothing.as_ref().ok_or_else(|| {
        Error::invalid(
            "run",
            "its avatar has no clothing layer (trained with data.clothing = \"none\"): there is no garment to fit",
        )
    })?;
    let canonical = tensor_points(layer.vertices.val())?;
    let depth = avatar.clothing_skinning_depth()?;
    let (pinned, pin_rule) = pinned_vertices_skinned(
        &canonical,
        layer.faces(),
        pin_top,
        pin_rule,
        depth.as_deref(),
    );
    let pinned: Vec<u32> = pinned.into_iter().map(|v| v as u32).collect();
    let canonical_rest = points(&canonical);
    let faces = layer.faces().to_vec();
    let mut cloth = Vec::with_capacity(avatar.frame_count());
    let mut body = Vec::with_capacity(avatar.frame_count());
    let mut body_faces = Vec::new();
    for t in 0..avatar.frame_count() {
        let m = avatar.posed_meshes(t)?;
        let c = m
            .clothing
            .ok_or_else(|| Error::invalid("run", "a posed frame without its clothing mesh"))?;
        cloth.push(points(&c.positions));
        body.push(points(&m.body.positions));
        body_faces = m.body.faces;
    }
    let frame_numbers = run.capture.frames().to_vec();
    if frame_numbers.len() != cloth.len() {
        return Err(Error::invalid(
            "run",
            format!(
                "the avatar has {} frames but its capture selection {}",
                cloth.len(),
                frame_numbers.len()
            ),
        ));
    }
    if smooth > 0.0 {
        smooth_motion(&mut cloth, &frame_numbers, smooth)?;
        smooth_motion(&mut body, &frame_numbers, smooth)?;
    }
    let rest = match rest {
        RestShape::Canonical => canonical_rest,
        RestShape::FirstFrame => cloth
            .get(first_frame.saturating_sub(1))
            .cloned()
            .ok_or_else(|| {
                Error::invalid(
                    "fit.first_frame",
                    format!(
                        "a frame of the run's {} training frames (rest = \"first-frame\")",
                        cloth.len()
                    ),
                )
            })?,
    };
    Ok(ReconstructedMotion {
        sequence: EvalSequence {
            rest,
            cloth_faces: faces,
            cloth,
            body: Some(BodySequence {
                frames: body,
                faces: body_faces,
            }),
            material: reference,
            pinned,
        },
        frame_numbers,
        pin_rule,
    })
}
