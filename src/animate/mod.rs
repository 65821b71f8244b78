//! A trained avatar in a new motion (PICA §3.4, "physics-integrated" animation; issue #15): the
//! body by LBS of the trained canonical body, the clothing by a [`ClothDriver`] stepped once per
//! frame against that moving body — the implicit solver or the cloth GNN — or by LBS plus the
//! non-rigid deformer, as in training (`--cloth lbs`, the comparison).
//!
//! * **Body**: [`Avatar::posed_meshes_for`]: the motion's pose and translation, the trained β,
//!   the deformer at the mean trained latent.
//! * **Start** (PICA: `G_0` from eq. dfm at the motion's first frame): the clothing starts at its
//!   LBS pose of frame 0 with zero velocity. Optional `settle_frames` driver steps with the body
//!   held at frame 0 let it hang before the motion starts; the CLI's default is none, because
//!   the reconstruction is already draped and settling makes it sag and swing again.
//! * **Pins**: the waistband follows its LBS pose every frame: the canonical clothing vertices
//!   within `pin_top` of the highest ([`PinRule::HeightBand`], the default), or its top boundary
//!   loop and the vertices within `pin_top` of it ([`PinRule::TopLoop`],
//!   [`crate::cloth::pins::waistband`]); `pica cloth fit --run` has the same choice.
//! * **Rest state**: the solver's is the trained canonical clothing mesh; the GNN's is the
//!   garment as it starts (HOOD's "from any pose").
//! * A frame the driver cannot advance stops the animation with an error naming the frame; the
//!   solver's unconverged frames are counted in [`Animation::unconverged`], never hidden.

pub mod output;

use crate::avatar::Avatar;
use crate::body::BodyParams;
use crate::cloth::Material;
use crate::cloth::driver::{BodyFrame, ClothDriver, DriverReport};
use crate::cloth::gnn::{ClothGnn, GnnDriver};
pub use crate::cloth::pins::{PinRule, pinned_vertices, pinned_vertices_skinned, waistband};
use crate::cloth::sequence::{BodyMotion, ClothSequence};
use crate::cloth::solver::{BodyStep, ClothModel, ClothSimulator, SolverConfig};
use crate::geometry::tensor_points;
use crate::{Error, Result};
use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// What moves the clothing layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClothMode {
    /// LBS of the canonical clothing plus the non-rigid deformer (what training fits).
    Lbs,
    /// The implicit cloth solver ([`ClothSimulator`]).
    Solver,
    /// The cloth GNN ([`GnnDriver`]).
    Gnn,
}

impl ClothMode {
    pub const ALL: [ClothMode; 3] = [ClothMode::Lbs, ClothMode::Solver, ClothMode::Gnn];

    pub fn name(self) -> &'static str {
        match self {
            ClothMode::Lbs => "lbs",
            ClothMode::Solver => "solver",
            ClothMode::Gnn => "gnn",
        }
    }
}

impl std::str::FromStr for ClothMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        ClothMode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                Error::invalid(
                    "cloth driver",
                    format!("`{s}`; expected one of lbs, solver, gnn"),
                )
            })
    }
}

/// Implicit steps per frame of the solver driving an animation. One step per frame (the
/// simulator's default, with doubling on failure) lets fast limbs tunnel through a skirt: in
/// `scripts/measure_robustness.sh` a walk at amplitude 1.25 and speed 1.5 left 17% of the
/// skirt inside the legs at worst with 36 of 60 frames unconverged (210 s of cloth); at 4 steps
/// 0.67% with 1 unconverged (17 s), and the demo's held-out motion took 7.4 s instead of 9.0 s.
pub const ANIMATION_SUBSTEPS: usize = 4;

/// The solver settings of `pica animate`, `pica tryon`, `pica eval --cloth`, the demo and
/// `benches/animate.rs`: HOOD's defaults with [`ANIMATION_SUBSTEPS`] steps per frame at `fps`.
pub fn animation_solver(fps: f64) -> SolverConfig {
    SolverConfig {
        fps,
        substeps: ANIMATION_SUBSTEPS,
        max_substeps: SolverConfig::default().max_substeps.max(ANIMATION_SUBSTEPS),
        ..SolverConfig::default()
    }
}

/// How the clothing is driven ([`animate`]).
#[derive(Debug, Clone)]
pub struct ClothDrive {
    pub mode: ClothMode,
    pub material: Material,
    /// The implicit solver's settings (its `fps` must be the motion's).
    pub solver: SolverConfig,
    /// The network, for [`ClothMode::Gnn`].
    pub gnn: Option<ClothGnn>,
    /// Pinned waistband height (or width, for [`PinRule::TopLoop`]), m.
    pub pin_top: f64,
    /// Which vertices are pinned.
    pub pin_rule: PinRule,
    /// Driver steps with the body held at frame 0 before the motion.
    pub settle_frames: usize,
}

impl ClothDrive {
    /// LBS clothing (no driver).
    pub fn lbs() -> Self {
        Self {
            mode: ClothMode::Lbs,
            material: Material::default(),
            solver: SolverConfig::default(),
            gnn: None,
            pin_top: 0.01,
            pin_rule: PinRule::HeightBand,
            settle_frames: 0,
        }
    }
}

/// One animated frame.
#[derive(Debug, Clone)]
pub struct AnimatedFrame {
    /// Posed body vertices.
    pub body: Vec<Vec3>,
    /// Clothing vertices (world space), if the avatar has a clothing layer.
    pub clothing: Option<Vec<Vec3>>,
    /// The driver's step into this frame (none at frame 0 and for LBS).
    pub report: Option<DriverReport>,
    /// Seconds posing the body (and the LBS clothing) for this frame.
    pub lbs_seconds: f64,
    /// Seconds of the cloth step into this frame.
    pub cloth_seconds: f64,
}

/// A whole animation's meshes.
#[derive(Debug, Clone)]
pub struct Animation {
    pub mode: ClothMode,
    pub material: Material,
    pub body_faces: Vec<[usize; 3]>,
    pub clothing_faces: Vec<[usize; 3]>,
    pub pinned: Vec<usize>,
    /// The driver's preparation of frame 0 (the GNN's warm start), then the settling steps.
    pub start: Vec<DriverReport>,
    pub frames: Vec<AnimatedFrame>,
    /// Solver frames that ended above the Newton tolerance.
    pub unconverged: Vec<usize>,
}

impl Animation {
    /// The clothing over the motion as a cloth sequence with its body (`pica cloth eval`
    /// reads it); `None` without a clothing layer.
    pub fn cloth_sequence(&self, fps: f64) -> Option<ClothSequence> {
        let frames: Option<Vec<Vec<DVec3>>> = self
            .frames
            .iter()
            .map(|f| f.clothing.as_ref().map(|c| dvec(c)))
            .collect();
        Some(ClothSequence {
            faces: self.clothing_faces.clone(),
            frames: frames?,
            material: self.material,
            fps,
            body: Some(BodyMotion {
                faces: self.body_faces.clone(),
                frames: self.frames.iter().map(|f| dvec(&f.body)).collect(),
            }),
            pinned: self.pinned.clone(),
        })
    }
}

fn dvec(p: &[Vec3]) -> Vec<DVec3> {
    p.iter().map(|v| v.as_dvec3()).collect()
}

fn faces_usize(faces: &[[u32; 3]]) -> Vec<[usize; 3]> {
    faces.iter().map(|f| f.map(|v| v as usize)).collect()
}

/// Animates `avatar` through `poses` (module doc); `on_frame(index, frame)` sees each frame as
/// it is made (progress bars). Errors: an empty motion, a driver without a clothing layer, the
/// GNN mode without a network, a frame the driver fails on (named).
pub fn animate(
    avatar: &Avatar,
    poses: &[BodyParams],
    drive: &ClothDrive,
    mut on_frame: impl FnMut(usize, &AnimatedFrame),
) -> Result<Animation> {
    if poses.is_empty() {
        return Err(Error::invalid("motion", "it has no frames"));
    }
    if !(drive.pin_top.is_finite() && drive.pin_top >= 0.0) {
        return Err(Error::invalid(
            "pin_top",
            format!("a height ≥ 0 in metres, got {}", drive.pin_top),
        ));
    }
    let pose_frame = |t: usize| -> Result<(Vec<Vec3>, Option<Vec<Vec3>>, f64)> {
        let clock = Instant::now();
        let m = avatar.posed_meshes_for(&poses[t])?;
        Ok((
            m.body.positions,
            m.clothing.map(|c| c.positions),
            clock.elapsed().as_secs_f64(),
        ))
    };
    let body_faces = faces_usize(avatar.body.faces());
    let layer = avatar.clothing.as_ref();
    let clothing_faces = layer.map(|l| faces_usize(l.faces())).unwrap_or_default();
    let mut frames = Vec::with_capacity(poses.len());
    let (body0, cloth0, lbs0) = pose_frame(0)?;

    if drive.mode == ClothMode::Lbs {
        let first = AnimatedFrame {
            body: body0,
            clothing: cloth0,
            report: None,
            lbs_seconds: lbs0,
            cloth_seconds: 0.0,
        };
        on_frame(0, &first);
        frames.push(first);
        for t in 1..poses.len() {
            let (body, clothing, lbs_seconds) = pose_frame(t)?;
            let f = AnimatedFrame {
                body,
                clothing,
                report: None,
                lbs_seconds,
                cloth_seconds: 0.0,
            };
            on_frame(t, &f);
            frames.push(f);
        }
        return Ok(Animation {
            mode: drive.mode,
            material: drive.material,
            body_faces,
            clothing_faces,
            pinned: Vec::new(),
            start: Vec::new(),
            frames,
            unconverged: Vec::new(),
        });
    }

    let layer = layer.ok_or_else(|| {
        Error::invalid(
            "cloth driver",
            format!(
                "--cloth {} needs a clothing layer; this avatar was trained with data.clothing = \"none\" (use --cloth lbs)",
                drive.mode.name()
            ),
        )
    })?;
    let cloth0 =
        cloth0.ok_or_else(|| Error::invalid("avatar", "a posed frame without its clothing"))?;
    let canonical = tensor_points(layer.vertices.val())?;
    let depth = avatar.clothing_skinning_depth()?;
    let (pinned, _) = pinned_vertices_skinned(
        &canonical,
        layer.faces(),
        drive.pin_top,
        drive.pin_rule,
        depth.as_deref(),
    );
    let pins_of = |c: &[Vec3]| -> Vec<DVec3> { pinned.iter().map(|&v| c[v].as_dvec3()).collect() };
    let mut driver: Box<dyn ClothDriver> = match drive.mode {
        ClothMode::Solver => {
            let model = ClothModel::new(
                dvec(&canonical),
                clothing_faces.clone(),
                &drive.material,
                drive.solver.flat_rest_bending,
            )?;
            let mut sim = ClothSimulator::new(model, drive.solver.clone(), pinned.clone())?;
            sim.set_state(dvec(&cloth0), vec![DVec3::ZERO; cloth0.len()])?;
            Box::new(sim)
        }
        ClothMode::Gnn => {
            let gnn = drive.gnn.clone().ok_or_else(|| {
                Error::invalid("cloth driver", "--cloth gnn needs a network (--gnn MODEL)")
            })?;
            Box::new(GnnDriver::new(
                gnn,
                dvec(&cloth0),
                &clothing_faces,
                pinned.clone(),
                drive.material,
            )?)
        }
        ClothMode::Lbs => unreachable!("handled above"),
    };
    let body0d = dvec(&body0);
    let pins0 = pins_of(&cloth0);
    let mut start = Vec::new();
    let at = |t: usize, e: Error| {
        Error::invalid(
            "animation",
            format!("the {} driver failed at frame {t}: {e}", drive.mode.name()),
        )
    };
    if let Some(r) = driver
        .start(
            Some(BodyFrame {
                faces: &body_faces,
                positions: &body0d,
            }),
            Some(&pins0),
        )
        .map_err(|e| at(0, e))?
    {
        start.push(r);
    }
    let mut unconverged = Vec::new();
    for _ in 0..drive.settle_frames {
        let r = driver
            .step(
                Some(BodyStep {
                    faces: &body_faces,
                    start: &body0d,
                    end: &body0d,
                }),
                Some(&pins0),
            )
            .map_err(|e| at(0, e))?;
        start.push(r);
    }
    let first = AnimatedFrame {
        body: body0,
        clothing: Some(checked_positions(driver.positions(), 0)?),
        report: None,
        lbs_seconds: lbs0,
        cloth_seconds: start.iter().map(|r| r.seconds()).sum(),
    };
    on_frame(0, &first);
    frames.push(first);
    let mut body_prev = body0d;
    for t in 1..poses.len() {
        let (body, lbs_clothing, lbs_seconds) = pose_frame(t)?;
        let lbs_clothing = lbs_clothing
            .ok_or_else(|| Error::invalid("avatar", "a posed frame without its clothing"))?;
        let body_d = dvec(&body);
        let clock = Instant::now();
        let r = driver
            .step(
                Some(BodyStep {
                    faces: &body_faces,
                    start: &body_prev,
                    end: &body_d,
                }),
                Some(&pins_of(&lbs_clothing)),
            )
            .map_err(|e| at(t, e))?;
        let cloth_seconds = clock.elapsed().as_secs_f64();
        if !r.converged() {
            unconverged.push(t);
        }
        let f = AnimatedFrame {
            body,
            clothing: Some(checked_positions(driver.positions(), t)?),
            report: Some(r),
            lbs_seconds,
            cloth_seconds,
        };
        on_frame(t, &f);
        frames.push(f);
        body_prev = body_d;
    }
    Ok(Animation {
        mode: drive.mode,
        material: drive.material,
        body_faces,
        clothing_faces,
        pinned,
        start,
        frames,
        unconverged,
    })
}

/// The driver's positions as f32, refusing a diverged (non-finite) state with its frame.
fn checked_positions(p: &[DVec3], t: usize) -> Result<Vec<Vec3>> {
    if let Some(i) = p.iter().position(|q| !q.is_finite()) {
        return Err(Error::invalid(
            "animation",
            format!("the cloth diverged at frame {t}: vertex {i} is not finite"),
        ));
    }
    Ok(p.iter().map(|q| q.as_vec3()).collect())
}
