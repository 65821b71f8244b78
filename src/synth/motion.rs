//! Procedural body motions on a model's own skeleton (issue #5, item 2): walk cycle, arm swing,
//! torso twist, squat and turn, and the two presets a synthetic capture uses — a training motion
//! (walk + arm swing) and a held-out motion with novel poses (squat + twist + turn).
//!
//! Every motion is a product of layers. A layer gives each driven joint a rotation
//! `exp(θ(t) · e(t) · â)` about an axis `â` computed from the rest bones ([`rig::Skeleton::swing_axis`]),
//! with `θ(t)` a phase-shifted sinusoid and `e(t)` the ease-in envelope
//! `e = 3s² − 2s³`, `s = min(1, frame / ease_frames)` ([`ease`]): e(0) = e'(0) = 0, so frame 0
//! is exactly the rest pose (cloth simulation starts at rest) and every joint angle is C¹ in time.
//!
//! The root translation is computed, not guessed: its height keeps the soft-minimum of the posed
//! sole points on the rest floor ([`ground::Soles::lift`]; the pelvis bob of the walk and the
//! pelvis drop of the squat come out of it), the walk moves forward at the speed its stride
//! covers (`v = 4 L sin(A_hip) f`, L the leg length, f the cadence), and motions with planted
//! feet (squat, held-out) keep the midpoint of the ankles where it is at rest.

pub mod ground;
pub mod limits;
pub mod preview;
pub mod rig;
pub mod smpl_params;

use crate::body::rotation::quat_to_axis_angle;
use crate::body::{BodyModel, BodySequence};
use crate::{Error, Result};
use glam::{DQuat, DVec3};
use ground::{Soles, forward_kinematics};
use ndarray::{Array2, Array3};
use rig::{Role, Skeleton};
use std::f64::consts::{PI, TAU};

/// Frames per second of procedural motions (the cloth simulator's rate).
pub const DEFAULT_FPS: f64 = 30.0;
/// Ease-in length in frames.
pub const DEFAULT_EASE_FRAMES: usize = 12;
/// Largest amplitude multiplier: at 1.25 the squat's knee reaches 2.38 rad (136°) and the ankle
/// 0.69 rad of dorsiflexion, inside their limits ([`limits::JOINT_LIMITS`]).
pub const MAX_AMPLITUDE: f64 = 1.25;
/// Largest speed multiplier.
pub const MAX_SPEED: f64 = 4.0;

/// Walk: strides per second at speed 1.
pub const WALK_CADENCE: f64 = 0.9;
/// Walk: hip flexion amplitude (rad) at amplitude 1.
pub const WALK_HIP: f64 = 0.35;
/// Walk: peak swing knee flexion (rad).
pub const WALK_KNEE: f64 = 1.0;
/// Walk: ankle dorsi/plantar flexion amplitude (rad).
pub const WALK_ANKLE: f64 = 0.1;
/// Walk: counter arm swing amplitude (rad).
pub const WALK_ARM: f64 = 0.3;
/// Walk: pelvis yaw amplitude (rad).
pub const WALK_PELVIS_YAW: f64 = 0.08;

/// Which motion to make.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionKind {
    /// Walk cycle: hips, knees, ankles, counter arm swing, pelvis yaw and bob, forward travel.
    Walk,
    /// Arm swing (shoulders forward/back in antiphase, elbows flexing).
    Arms,
    /// Torso twist (spine yaw).
    Twist,
    /// Squat with planted feet (hips, knees, ankles, forward lean, arms forward).
    Squat,
    /// Turn on the spot (root yaw).
    Turn,
    /// Training preset: walk + arm swing.
    Train,
    /// Held-out preset (novel poses): squat + torso twist + turn.
    Heldout,
}

impl MotionKind {
    pub const ALL: [MotionKind; 7] = [
        MotionKind::Walk,
        MotionKind::Arms,
        MotionKind::Twist,
        MotionKind::Squat,
        MotionKind::Turn,
        MotionKind::Train,
        MotionKind::Heldout,
    ];

    pub fn name(self) -> &'static str {
        match self {
            MotionKind::Walk => "walk",
            MotionKind::Arms => "arms",
            MotionKind::Twist => "twist",
            MotionKind::Squat => "squat",
            MotionKind::Turn => "turn",
            MotionKind::Train => "train",
            MotionKind::Heldout => "heldout",
        }
    }
}

impl std::str::FromStr for MotionKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        MotionKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                Error::invalid(
                    "motion kind",
                    format!(
                        "`{s}`; expected one of {}",
                        MotionKind::ALL.map(|k| k.name()).join(", ")
                    ),
                )
            })
    }
}

/// Parameters of a procedural motion.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionSpec {
    pub kind: MotionKind,
    pub frames: usize,
    pub fps: f64,
    /// Multiplier of every joint amplitude, in (0, [`MAX_AMPLITUDE`]].
    pub amplitude: f64,
    /// Multiplier of every cycle frequency (and so of the walking speed), in (0, [`MAX_SPEED`]].
    pub speed: f64,
    /// Frames of ease-in from the rest pose (≥ 1).
    pub ease_frames: usize,
    /// Walk on the spot instead of travelling forward.
    pub in_place: bool,
}

impl MotionSpec {
    /// `frames` frames of `kind` with the defaults (30 fps, amplitude 1, speed 1).
    pub fn new(kind: MotionKind, frames: usize) -> Self {
        MotionSpec {
            kind,
            frames,
            fps: DEFAULT_FPS,
            amplitude: 1.0,
            speed: 1.0,
            ease_frames: DEFAULT_EASE_FRAMES,
            in_place: false,
        }
    }

    /// Checks the ranges documented on the fields.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str, why: String| Err(Error::invalid(what, why));
        if self.frames == 0 {
            return bad("motion frames", "at least 1 frame".into());
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return bad("motion fps", format!("a positive rate, got {}", self.fps));
        }
        if !(self.amplitude > 0.0 && self.amplitude <= MAX_AMPLITUDE) {
            return bad(
                "motion amplitude",
                format!("in (0, {MAX_AMPLITUDE}], got {}", self.amplitude),
            );
        }
        if !(self.speed > 0.0 && self.speed <= MAX_SPEED) {
            return bad(
                "motion speed",
                format!("in (0, {MAX_SPEED}], got {}", self.speed),
            );
        }
        if self.ease_frames == 0 {
            return bad("motion ease frames", "at least 1".into());
        }
        Ok(())
    }
}

/// Ease-in envelope `e = 3s² − 2s³`, `s = clamp(frame / ease_frames, 0, 1)` (C¹, e(0) = 0).
pub fn ease(frame: f64, ease_frames: f64) -> f64 {
    let s = (frame / ease_frames).clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

/// `∫₀^frame e` in frames: `E (s³ − s⁴/2)` while easing, then `E/2 + (frame − E)`.
fn ease_integral(frame: f64, ease_frames: f64) -> f64 {
    let s = (frame / ease_frames).clamp(0.0, 1.0);
    ease_frames * (s.powi(3) - 0.5 * s.powi(4)) + (frame - ease_frames).max(0.0)
}

/// Per-frame state a layer writes into.
struct Frame {
    /// Local rotation per model joint (root first).
    local: Vec<DQuat>,
    /// Horizontal root travel (metres).
    travel: DVec3,
}

impl Frame {
    /// Post-multiplies joint `role`'s rotation by `angle` about `axis`.
    fn rotate(&mut self, skel: &Skeleton, role: Role, axis: DVec3, angle: f64) {
        let j = skel.joint(role);
        self.local[j] *= DQuat::from_axis_angle(axis, angle);
    }
}

/// Time of a frame in seconds, envelope and the spec.
struct Clock<'a> {
    t: f64,
    e: f64,
    frame: f64,
    spec: &'a MotionSpec,
}

/// Walk cycle, phase `φ = 2π f t`: hip `A_h sin φ` (right leg in antiphase; heel strike at
/// φ = π/2, toe-off at 3π/2), knee `A_k ((1 + cos(φ + 0.5)) / 2)⁴` (one-way, peaking early in
/// swing, nearly straight with zero rate at heel strike), ankle `−A_a sin φ + 0.3 knee` (toe
/// up at heel strike, down at push-off, lifted in swing),
/// shoulders in antiphase to the hips, elbows slightly flexed, pelvis yaw, forward travel.
fn walk(skel: &Skeleton, c: &Clock, f: &mut Frame) {
    let a = c.spec.amplitude * c.e;
    let freq = WALK_CADENCE * c.spec.speed;
    let phi = TAU * freq * c.t;
    let forward = DVec3::Z;
    for (side, offset) in [(false, 0.0), (true, PI)] {
        let r = |role: Role| if side { role.mirror() } else { role };
        let p = phi + offset;
        let hip = WALK_HIP * p.sin();
        let knee = WALK_KNEE * (0.5 * (1.0 + (p + 0.5).cos())).powi(4);
        let ankle = -WALK_ANKLE * p.sin() + 0.3 * knee;
        f.rotate(
            skel,
            r(Role::LeftHip),
            skel.sagittal_axis(r(Role::LeftHip), forward),
            a * hip,
        );
        f.rotate(
            skel,
            r(Role::LeftKnee),
            skel.sagittal_axis(r(Role::LeftKnee), -forward),
            a * knee,
        );
        f.rotate(
            skel,
            r(Role::LeftAnkle),
            skel.sagittal_axis(r(Role::LeftAnkle), DVec3::Y),
            a * ankle,
        );
        // The arm swings with the opposite leg.
        let arm = -WALK_ARM * p.sin();
        f.rotate(
            skel,
            r(Role::LeftShoulder),
            skel.swing_axis(r(Role::LeftShoulder), forward),
            a * arm,
        );
        let elbow = 0.25 + 0.1 * (1.0 - p.sin());
        f.rotate(
            skel,
            r(Role::LeftElbow),
            skel.swing_axis(r(Role::LeftElbow), forward),
            a * elbow,
        );
    }
    // Pelvis turns with the leading leg (left forward = yaw towards −Y rotation), the thorax
    // counter-rotates.
    let yaw = WALK_PELVIS_YAW * phi.sin();
    f.rotate(skel, Role::Pelvis, DVec3::Y, -a * yaw);
    f.rotate(skel, Role::Spine2, DVec3::Y, 0.5 * a * yaw);
    f.rotate(skel, Role::Spine3, DVec3::Y, 0.5 * a * yaw);
    if !c.spec.in_place {
        let speed = 4.0 * skel.leg_length() * (c.spec.amplitude * WALK_HIP).sin() * freq;
        let dist = speed * ease_integral(c.frame, c.spec.ease_frames as f64) / c.spec.fps;
        f.travel += forward * dist;
    }
}

/// Arm swing at 0.8 Hz: shoulders `±0.7 sin φ` forward/back in antiphase, elbows
/// `0.2 + 0.5 (1 − cos φ)/2` (one-way), collars a little with the shoulders.
fn arms(skel: &Skeleton, c: &Clock, f: &mut Frame, gain: f64) {
    let a = c.spec.amplitude * c.e * gain;
    let phi = TAU * 0.8 * c.spec.speed * c.t;
    for (side, offset) in [(false, 0.0), (true, PI)] {
        let r = |role: Role| if side { role.mirror() } else { role };
        let p = phi + offset;
        f.rotate(
            skel,
            r(Role::LeftShoulder),
            skel.swing_axis(r(Role::LeftShoulder), DVec3::Z),
            a * 0.7 * p.sin(),
        );
        f.rotate(
            skel,
            r(Role::LeftCollar),
            skel.swing_axis(r(Role::LeftCollar), DVec3::Z),
            a * 0.1 * p.sin(),
        );
        let elbow = 0.2 + 0.5 * 0.5 * (1.0 - p.cos());
        f.rotate(
            skel,
            r(Role::LeftElbow),
            skel.swing_axis(r(Role::LeftElbow), DVec3::Z),
            a * elbow,
        );
    }
}

/// Torso twist at 0.5 Hz: total spine yaw `0.6 sin φ` split over the three spine joints, the
/// neck turning back a third of it (the head stays nearer the view direction).
fn twist(skel: &Skeleton, c: &Clock, f: &mut Frame) {
    let a = c.spec.amplitude * c.e;
    let yaw = 0.6 * (TAU * 0.5 * c.spec.speed * c.t).sin() * a;
    for (role, share) in [
        (Role::Spine1, 0.3),
        (Role::Spine2, 0.35),
        (Role::Spine3, 0.35),
    ] {
        f.rotate(skel, role, skel.bone(role), share * yaw);
    }
    f.rotate(skel, Role::Neck, skel.bone(Role::Neck), -yaw / 3.0);
}

/// Squat at 0.4 Hz, depth `d = (1 − cos φ)/2 · e`: hip flexion `1.35 d`, knee `1.9 d`, ankle
/// dorsiflexion `knee − hip` (the foot stays flat, the shin leans `0.55 d` forward), forward
/// lean `0.35 d`, arms forward `1.0 d`.
fn squat(skel: &Skeleton, c: &Clock, f: &mut Frame) {
    let d = c.spec.amplitude * c.e * 0.5 * (1.0 - (TAU * 0.4 * c.spec.speed * c.t).cos());
    let (hip, knee) = (1.35 * d, 1.9 * d);
    for side in [false, true] {
        let r = |role: Role| if side { role.mirror() } else { role };
        f.rotate(
            skel,
            r(Role::LeftHip),
            skel.sagittal_axis(r(Role::LeftHip), DVec3::Z),
            hip,
        );
        f.rotate(
            skel,
            r(Role::LeftKnee),
            skel.sagittal_axis(r(Role::LeftKnee), -DVec3::Z),
            knee,
        );
        f.rotate(
            skel,
            r(Role::LeftAnkle),
            skel.sagittal_axis(r(Role::LeftAnkle), DVec3::Y),
            knee - hip,
        );
        f.rotate(
            skel,
            r(Role::LeftShoulder),
            skel.swing_axis(r(Role::LeftShoulder), DVec3::Z),
            1.0 * d,
        );
    }
    f.rotate(
        skel,
        Role::Spine1,
        skel.swing_axis(Role::Spine1, DVec3::Z),
        0.35 * d,
    );
}

/// Turn on the spot: root yaw `ω ∫ e dt` with `ω = 0.8 rad/s · speed · amplitude`.
fn turn(skel: &Skeleton, c: &Clock, f: &mut Frame) {
    let omega = 0.8 * c.spec.speed * c.spec.amplitude;
    let yaw = omega * ease_integral(c.frame, c.spec.ease_frames as f64) / c.spec.fps;
    // Pre-multiply: the turn is about the world vertical, outside the pelvis wiggle.
    let root = skel.joint(Role::Pelvis);
    f.local[root] = DQuat::from_axis_angle(DVec3::Y, yaw) * f.local[root];
}

/// Makes the motion `spec` for `model` (see the module docs) in its template shape (zero
/// betas). Deterministic: the same inputs give the same bytes.
pub fn generate(model: &BodyModel, spec: &MotionSpec) -> Result<BodySequence> {
    generate_with_betas(model, spec, &[])
}

/// Makes the motion `spec` for `model` with shape `betas` (finite, at most
/// [`BodyModel::num_betas`]; missing ones are zero): the joint rotations and the root
/// translation (sole contact, planted ankles) are computed on the shaped skeleton
/// ([`BodyModel::shaped`]), and the sequence carries the betas (padded to the model's shape
/// directions), so posing `model` with it moves the shaped body. Zero betas give exactly
/// [`generate`]'s sequence.
pub fn generate_with_betas(
    model: &BodyModel,
    spec: &MotionSpec,
    betas: &[f32],
) -> Result<BodySequence> {
    spec.validate()?;
    let shaped = model.shaped(betas)?;
    let mut betas = betas.to_vec();
    betas.resize(model.num_betas(), 0.0);
    let model = &shaped;
    let skel = Skeleton::resolve(model)?;
    let soles = Soles::new(model, &skel);
    let nj = skel.joint_count();
    let plant = matches!(spec.kind, MotionKind::Squat | MotionKind::Heldout);
    let ankle_mid = |fk: &[(DQuat, DVec3)]| {
        0.5 * (fk[skel.joint(Role::LeftAnkle)].1 + fk[skel.joint(Role::RightAnkle)].1)
    };
    let rest_ankles = ankle_mid(&forward_kinematics(&skel, &vec![DQuat::IDENTITY; nj]));
    let t_n = spec.frames;
    let mut go = Array2::<f32>::zeros((t_n, 3));
    let mut jp = Array3::<f32>::zeros((t_n, nj - 1, 3));
    let mut tr = Array2::<f32>::zeros((t_n, 3));
    for k in 0..t_n {
        let clock = Clock {
            t: k as f64 / spec.fps,
            e: ease(k as f64, spec.ease_frames as f64),
            frame: k as f64,
            spec,
        };
        let mut f = Frame {
            local: vec![DQuat::IDENTITY; nj],
            travel: DVec3::ZERO,
        };
        match spec.kind {
            MotionKind::Walk => walk(&skel, &clock, &mut f),
            MotionKind::Arms => arms(&skel, &clock, &mut f, 1.0),
            MotionKind::Twist => twist(&skel, &clock, &mut f),
            MotionKind::Squat => squat(&skel, &clock, &mut f),
            MotionKind::Turn => turn(&skel, &clock, &mut f),
            MotionKind::Train => {
                walk(&skel, &clock, &mut f);
                arms(&skel, &clock, &mut f, 0.5);
            }
            MotionKind::Heldout => {
                squat(&skel, &clock, &mut f);
                twist(&skel, &clock, &mut f);
                turn(&skel, &clock, &mut f);
            }
        }
        let fk = forward_kinematics(&skel, &f.local);
        let mut transl = f.travel;
        if plant {
            let d = rest_ankles - ankle_mid(&fk);
            transl.x += d.x;
            transl.z += d.z;
        }
        transl.y += soles.lift(&skel, &fk);
        for (j, q) in f.local.iter().enumerate() {
            let aa = quat_to_axis_angle(*q);
            for c in 0..3 {
                if j == 0 {
                    go[[k, c]] = aa[c] as f32;
                } else {
                    jp[[k, j - 1, c]] = aa[c] as f32;
                }
            }
        }
        for c in 0..3 {
            tr[[k, c]] = transl[c] as f32;
        }
    }
    BodySequence::new(
        format!("procedural:{}", spec.kind.name()),
        Some(spec.fps),
        betas,
        go,
        jp,
        Array2::zeros((t_n, model.num_expressions())),
        tr,
    )
}
