//! Procedural motions (`pica::synth::motion`) on the shipped CC0 test body: frame 0 is the rest
//! pose, the motions are smooth (C¹: bounded, continuous finite-difference velocities of the
//! posed joints), deterministic, inside human joint ranges (checked on the rotations and,
//! independently, on the posed skeleton: knees bend backwards, elbows forwards), the feet stay
//! on the floor, planted feet stay put, and the pica motion / smpl_params writers round-trip
//! through the body loaders. Bad input (missing joints, bad parameters) is a clear error.

#![allow(deprecated)] // Device::ndarray()

use burn::tensor::Device;
use glam::{DMat3, DVec3};
use pica::body::rotation::axis_angle_to_matrix;
use pica::body::{
    BodyModel, BodySequence, BodyTensors, MotionFormat, PoseBatch, detect_format, lbs, load_motion,
    load_smpl_params,
};
use pica::synth::motion::limits::check_joint_limits;
use pica::synth::motion::rig::Role;
use pica::synth::motion::smpl_params::{smplx_to_model, write_smpl_params};
use pica::synth::motion::{MAX_AMPLITUDE, MotionKind, MotionSpec, ease, generate};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn model() -> &'static BodyModel {
    static M: OnceLock<BodyModel> = OnceLock::new();
    M.get_or_init(|| {
        BodyModel::load_npz(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/body/makehuman-test.npz"),
        )
        .unwrap()
    })
}

fn dev() -> Device {
    Device::ndarray()
}

/// A scratch folder under the system temp dir, removed on drop.
struct Scratch(PathBuf);
impl Scratch {
    fn new(tag: &str) -> Self {
        let p = std::env::temp_dir().join(format!("pica-motion-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&p).unwrap();
        Scratch(p)
    }
}
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Posed joints and vertices of every frame: (T, J) and (T, V) points, via the library's LBS.
fn posed(seq: &BodySequence) -> (Vec<Vec<DVec3>>, Vec<Vec<DVec3>>) {
    let body = BodyTensors::new(model(), &dev());
    let batch = PoseBatch::from_sequence(seq, 0..seq.frame_count(), &body).unwrap();
    let out = lbs(&body, &batch).unwrap();
    let pts = |t: burn::tensor::Tensor<3>| -> Vec<Vec<DVec3>> {
        let [b, n, _] = t.dims();
        let v: Vec<f32> = t.into_data().try_into_vec_as().unwrap();
        (0..b)
            .map(|f| {
                (0..n)
                    .map(|i| {
                        let o = 3 * (f * n + i);
                        DVec3::new(v[o] as f64, v[o + 1] as f64, v[o + 2] as f64)
                    })
                    .collect()
            })
            .collect()
    };
    (pts(out.joints), pts(out.vertices))
}

fn joint(name: &str) -> usize {
    model().joint_names.iter().position(|n| n == name).unwrap()
}

fn spec(kind: MotionKind, frames: usize) -> MotionSpec {
    MotionSpec::new(kind, frames)
}

#[test]
fn frame_zero_is_the_rest_pose_for_every_kind() {
    for kind in MotionKind::ALL {
        let seq = generate(model(), &spec(kind, 20)).unwrap();
        assert_eq!(seq.frame_count(), 20);
        assert_eq!(seq.fps(), Some(30.0));
        assert!(
            seq.global_orient().row(0).iter().all(|&v| v == 0.0),
            "{kind:?}"
        );
        assert!(seq.transl().row(0).iter().all(|&v| v == 0.0), "{kind:?}");
        let jp = seq.joint_pose();
        assert!(
            jp.index_axis(ndarray::Axis(0), 0).iter().all(|&v| v == 0.0),
            "{kind:?}"
        );
        // ... and the motion does move afterwards.
        let moved = jp
            .index_axis(ndarray::Axis(0), 19)
            .iter()
            .any(|&v| v.abs() > 1e-3)
            || seq.global_orient().row(19).iter().any(|&v| v.abs() > 1e-3);
        assert!(moved, "{kind:?} does not move");
    }
}

#[test]
fn ease_envelope_is_c1_from_zero_to_one() {
    assert_eq!(ease(0.0, 12.0), 0.0);
    assert_eq!(ease(12.0, 12.0), 1.0);
    assert_eq!(ease(40.0, 12.0), 1.0);
    // Derivative 6s(1 − s)/E: zero at both ends, matched by central differences inside.
    let h = 1e-4;
    for f in [0.0, 3.0, 6.0, 11.0, 12.0] {
        let d = (ease(f + h, 12.0) - ease(f - h, 12.0)) / (2.0 * h);
        let s: f64 = f / 12.0;
        let exact = if f <= 0.0 || f >= 12.0 {
            0.0
        } else {
            6.0 * s * (1.0 - s) / 12.0
        };
        assert!((d - exact).abs() < 1e-3, "frame {f}: {d} vs {exact}");
    }
}

/// Largest per-frame joint displacement (velocity) and largest change of it between frames
/// (acceleration), metres per frame and per frame².
fn velocity_and_jerk(joints: &[Vec<DVec3>]) -> (f64, f64) {
    let v: Vec<Vec<DVec3>> = joints
        .windows(2)
        .map(|w| w[1].iter().zip(&w[0]).map(|(a, b)| *a - *b).collect())
        .collect();
    let vmax = v.iter().flatten().map(|d| d.length()).fold(0.0, f64::max);
    let amax = v
        .windows(2)
        .flat_map(|w| w[1].iter().zip(&w[0]).map(|(a, b)| (*a - *b).length()))
        .fold(0.0, f64::max);
    (vmax, amax)
}

/// Bounds at 30 fps: 5 m/s joint speed (a walking swing foot peaks near 4 m/s); 40 m/s² joint
/// acceleration (swing-foot accelerations in normal gait reach 30–60 m/s²), 15 m/s² for the
/// pelvis (about 1.5 g at heel strike).
const MAX_VEL: f64 = 5.0 / 30.0;
const MAX_ACC: f64 = 40.0 / 900.0;
const MAX_PELVIS_ACC: f64 = 15.0 / 900.0;

#[test]
fn motions_are_smooth_with_bounded_continuous_velocities() {
    for kind in MotionKind::ALL {
        let seq = generate(model(), &spec(kind, 90)).unwrap();
        let (joints, _) = posed(&seq);
        let (v, a) = velocity_and_jerk(&joints);
        assert!(v < MAX_VEL, "{kind:?}: joint speed {v} m/frame");
        assert!(a < MAX_ACC, "{kind:?}: velocity jump {a} m/frame²");
        let pelvis: Vec<Vec<DVec3>> = joints.iter().map(|p| vec![p[0]]).collect();
        let (_, ap) = velocity_and_jerk(&pelvis);
        assert!(
            ap < MAX_PELVIS_ACC,
            "{kind:?}: pelvis velocity jump {ap} m/frame²"
        );
        // The ease-in starts from rest: the first step is tiny.
        let first = joints[1]
            .iter()
            .zip(&joints[0])
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0, f64::max);
        assert!(first < 0.1 * MAX_VEL, "{kind:?}: first-frame step {first}");
    }
}

/// C¹ in continuous time: sampling the same motion 4× finer, the largest second difference
/// times fps² (an acceleration) stays put. A velocity discontinuity Δv would instead give
/// second differences ≈ Δv / fps, i.e. fps² · Δ² growing 4× with the rate.
#[test]
fn velocities_are_continuous_under_finer_sampling() {
    for kind in [MotionKind::Walk, MotionKind::Heldout, MotionKind::Train] {
        let accel = |fps: f64| {
            let k = fps / 30.0;
            let s = MotionSpec {
                fps,
                ease_frames: (12.0 * k) as usize,
                ..spec(kind, (60.0 * k) as usize)
            };
            let (joints, _) = posed(&generate(model(), &s).unwrap());
            velocity_and_jerk(&joints).1 * fps * fps
        };
        let (coarse, fine) = (accel(30.0), accel(120.0));
        assert!(
            fine < 1.5 * coarse,
            "{kind:?}: peak acceleration {coarse} m/s² at 30 fps, {fine} m/s² at 120 fps"
        );
    }
}

#[test]
fn the_smoothness_measure_catches_a_jump() {
    let seq = generate(model(), &spec(MotionKind::Walk, 40)).unwrap();
    let mut jp = seq.joint_pose().clone();
    for t in 20..40 {
        jp[[t, joint("LeftLeg") - 1, 0]] += 0.3;
    }
    let bad = BodySequence::new(
        "jump",
        seq.fps(),
        seq.betas().to_vec(),
        seq.global_orient().clone(),
        jp,
        seq.expression().clone(),
        seq.transl().clone(),
    )
    .unwrap();
    let (_, a) = velocity_and_jerk(&posed(&bad).0);
    assert!(
        a > MAX_ACC,
        "a 0.3 rad knee jump must exceed the bound, got {a}"
    );
}

#[test]
fn same_spec_same_bytes() {
    let dir = Scratch::new("det");
    let s = MotionSpec {
        amplitude: 0.8,
        speed: 1.3,
        ..spec(MotionKind::Train, 30)
    };
    let (a, b) = (dir.0.join("a.npz"), dir.0.join("b.npz"));
    generate(model(), &s).unwrap().save_npz(&a).unwrap();
    generate(model(), &s).unwrap().save_npz(&b).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    // A different parameter gives a different motion.
    let c = generate(model(), &MotionSpec { speed: 1.0, ..s }).unwrap();
    let d = generate(model(), &s).unwrap();
    assert_ne!(c.joint_pose(), d.joint_pose());
}

/// The world facing direction of the pelvis in frame t (the body faces +Z at rest).
fn facing(seq: &BodySequence, t: usize) -> DVec3 {
    let g = seq.global_orient().row(t);
    let r: DMat3 = axis_angle_to_matrix([g[0] as f64, g[1] as f64, g[2] as f64]);
    r * DVec3::Z
}

/// Knee and elbow bending direction on the posed skeleton (independent of the rotation
/// parametrisation): knees bend backwards, elbows forwards. Returns the worst violation.
fn worst_hinge_violation(seq: &BodySequence) -> f64 {
    let (joints, _) = posed(seq);
    let mut worst: f64 = 0.0;
    for (t, p) in joints.iter().enumerate() {
        let f = facing(seq, t);
        for (hip, knee, ankle) in [
            ("LeftUpLeg", "LeftLeg", "LeftFoot"),
            ("RightUpLeg", "RightLeg", "RightFoot"),
        ] {
            let thigh = p[joint(knee)] - p[joint(hip)];
            let shank = p[joint(ankle)] - p[joint(knee)];
            // Backward flexion: (thigh × shank) points to the body's left-to-right axis Y × F.
            let s = thigh
                .normalize()
                .cross(shank.normalize())
                .dot(DVec3::Y.cross(f));
            worst = worst.max(-s);
        }
        for (sh, el, wr) in [
            ("LeftArm", "LeftForeArm", "LeftHand"),
            ("RightArm", "RightForeArm", "RightHand"),
        ] {
            let upper = (p[joint(el)] - p[joint(sh)]).normalize();
            let fore = (p[joint(wr)] - p[joint(el)]).normalize();
            let s = upper.cross(fore).dot(upper.cross(f).normalize());
            worst = worst.max(-s);
        }
    }
    worst
}

#[test]
fn joints_stay_in_human_ranges_and_bend_the_right_way() {
    for kind in MotionKind::ALL {
        for amplitude in [1.0, MAX_AMPLITUDE] {
            let seq = generate(
                model(),
                &MotionSpec {
                    amplitude,
                    ..spec(kind, 75)
                },
            )
            .unwrap();
            check_joint_limits(model(), &seq)
                .unwrap_or_else(|e| panic!("{kind:?} at amplitude {amplitude}: {e}"));
            let w = worst_hinge_violation(&seq);
            assert!(
                w < 0.02,
                "{kind:?} at {amplitude}: hinge bends the wrong way by {w}"
            );
        }
    }
}

#[test]
fn a_knee_bent_forwards_is_caught_by_both_checks() {
    let seq = generate(model(), &spec(MotionKind::Squat, 40)).unwrap();
    let mut jp = seq.joint_pose().clone();
    let k = joint("LeftLeg") - 1;
    for t in 0..40 {
        for c in 0..3 {
            jp[[t, k, c]] = -jp[[t, k, c]];
        }
    }
    let bad = BodySequence::new(
        "bad-knee",
        seq.fps(),
        seq.betas().to_vec(),
        seq.global_orient().clone(),
        jp,
        seq.expression().clone(),
        seq.transl().clone(),
    )
    .unwrap();
    let err = check_joint_limits(model(), &bad).unwrap_err().to_string();
    assert!(
        err.contains("LeftLeg") && err.contains("hinge angle"),
        "{err}"
    );
    assert!(worst_hinge_violation(&bad) > 0.3);
}

#[test]
fn walking_feet_touch_the_floor_and_do_not_sink() {
    let floor = model()
        .v_template
        .column(1)
        .iter()
        .fold(f64::INFINITY, |a, &b| a.min(b as f64));
    for kind in [
        MotionKind::Walk,
        MotionKind::Train,
        MotionKind::Squat,
        MotionKind::Heldout,
    ] {
        let seq = generate(model(), &spec(kind, 90)).unwrap();
        let (_, verts) = posed(&seq);
        for (t, v) in verts.iter().enumerate() {
            let low = v.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
            assert!(
                low > floor - 0.01,
                "{kind:?} frame {t}: sinks {} m",
                floor - low
            );
            assert!(
                low < floor + 0.015,
                "{kind:?} frame {t}: floats {} m",
                low - floor
            );
        }
    }
}

#[test]
fn walk_travels_forward_with_a_pelvis_bob_and_in_place_does_not() {
    let seq = generate(model(), &spec(MotionKind::Walk, 90)).unwrap();
    let tr = seq.transl();
    assert!(tr[[89, 2]] > 1.5, "walked {} m in 3 s", tr[[89, 2]]);
    assert!(tr.column(2).windows(2).into_iter().all(|w| w[1] >= w[0]));
    let ys: Vec<f32> = tr.column(1).iter().copied().skip(20).collect();
    let bob =
        ys.iter().cloned().fold(f32::MIN, f32::max) - ys.iter().cloned().fold(f32::MAX, f32::min);
    assert!(bob > 0.005 && bob < 0.08, "pelvis bob {bob} m");
    let still = generate(
        model(),
        &MotionSpec {
            in_place: true,
            ..spec(MotionKind::Walk, 90)
        },
    )
    .unwrap();
    assert!(still.transl().column(2).iter().all(|&z| z == 0.0));
}

#[test]
fn squat_keeps_the_ankles_planted_and_drops_the_pelvis() {
    let seq = generate(model(), &spec(MotionKind::Squat, 75)).unwrap();
    let (joints, _) = posed(&seq);
    for ankle in ["LeftFoot", "RightFoot"] {
        let j = joint(ankle);
        for p in &joints {
            let d = p[j] - joints[0][j];
            assert!(d.length() < 0.02, "{ankle} moves {d:?}");
        }
    }
    // Bottom of the squat at 1.25 s (frame 37/38): the pelvis is far down.
    let drop = joints[0][0].y - joints[37][0].y;
    assert!(drop > 0.2, "pelvis drop {drop}");
}

#[test]
fn pica_motion_file_round_trips_through_load_motion() {
    let dir = Scratch::new("rt");
    let seq = generate(model(), &spec(MotionKind::Heldout, 25)).unwrap();
    let path = dir.0.join("m.npz");
    seq.save_npz(&path).unwrap();
    assert_eq!(detect_format(&path).unwrap(), MotionFormat::Pica);
    let back = load_motion(&path, model()).unwrap();
    assert_eq!(back.joint_pose(), seq.joint_pose());
    assert_eq!(back.global_orient(), seq.global_orient());
    assert_eq!(back.transl(), seq.transl());
    assert_eq!(back.fps(), Some(30.0));
}

#[test]
fn smpl_params_round_trip_maps_joints_by_role() {
    let dir = Scratch::new("sp");
    let seq = generate(model(), &spec(MotionKind::Train, 25)).unwrap();
    let path = dir.0.join("smpl_params.npz");
    write_smpl_params(&path, model(), &seq).unwrap();
    assert_eq!(detect_format(&path).unwrap(), MotionFormat::SmplParams);
    let smplx = load_smpl_params(&path).unwrap();
    assert_eq!(smplx.joint_count(), 55);
    // SMPL-X left_knee (joint 4) carries cmu_mb LeftLeg's rotation, left_elbow (18) LeftForeArm's.
    for (role, name) in [
        (Role::LeftKnee, "LeftLeg"),
        (Role::LeftElbow, "LeftForeArm"),
    ] {
        let k = role.smplx_index();
        assert_eq!(
            smplx.joint_pose().index_axis(ndarray::Axis(1), k - 1),
            seq.joint_pose()
                .index_axis(ndarray::Axis(1), joint(name) - 1)
        );
    }
    let back = smplx_to_model(&smplx, model()).unwrap();
    assert_eq!(back.joint_pose(), seq.joint_pose());
    assert_eq!(back.global_orient(), seq.global_orient());
    assert_eq!(back.transl(), seq.transl());
}

#[test]
fn smpl_params_writer_refuses_joints_it_cannot_store() {
    let dir = Scratch::new("sp-bad");
    let seq = generate(model(), &spec(MotionKind::Walk, 5)).unwrap();
    let mut jp = seq.joint_pose().clone();
    jp[[3, joint("LHipJoint") - 1, 1]] = 0.1;
    let bad = BodySequence::new(
        "hipjoint",
        seq.fps(),
        seq.betas().to_vec(),
        seq.global_orient().clone(),
        jp,
        seq.expression().clone(),
        seq.transl().clone(),
    )
    .unwrap();
    let path = dir.0.join("x.npz");
    let err = write_smpl_params(&path, model(), &bad)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("LHipJoint") && err.contains("frame 3"),
        "{err}"
    );
    assert!(!path.exists(), "no partial output");
}

#[test]
fn smplx_joint_names_drive_the_same_motion() {
    let mut m = model().clone();
    for role in Role::ALL {
        let j = joint(role.cmu_name());
        m.joint_names[j] = role.smplx_name().to_string();
    }
    let a = generate(model(), &spec(MotionKind::Heldout, 20)).unwrap();
    let b = generate(&m, &spec(MotionKind::Heldout, 20)).unwrap();
    assert_eq!(a.joint_pose(), b.joint_pose());
    assert_eq!(a.transl(), b.transl());
}

#[test]
fn missing_joints_and_bad_parameters_are_clear_errors() {
    let mut m = model().clone();
    m.joint_names[joint("LeftLeg")] = "KneeL".into();
    let err = generate(&m, &spec(MotionKind::Walk, 10))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`LeftLeg`") && err.contains("`left_knee`") && err.contains("KneeL"),
        "{err}"
    );
    let mut m = model().clone();
    m.joint_names.clear();
    let err = generate(&m, &spec(MotionKind::Walk, 10))
        .unwrap_err()
        .to_string();
    assert!(err.contains("joint_names"), "{err}");
    for (s, what) in [
        (
            MotionSpec {
                frames: 0,
                ..spec(MotionKind::Walk, 1)
            },
            "frames",
        ),
        (
            MotionSpec {
                amplitude: 0.0,
                ..spec(MotionKind::Walk, 5)
            },
            "amplitude",
        ),
        (
            MotionSpec {
                amplitude: 2.0,
                ..spec(MotionKind::Walk, 5)
            },
            "amplitude",
        ),
        (
            MotionSpec {
                speed: -1.0,
                ..spec(MotionKind::Walk, 5)
            },
            "speed",
        ),
        (
            MotionSpec {
                fps: 0.0,
                ..spec(MotionKind::Walk, 5)
            },
            "fps",
        ),
        (
            MotionSpec {
                ease_frames: 0,
                ..spec(MotionKind::Walk, 5)
            },
            "ease",
        ),
    ] {
        let err = generate(model(), &s).unwrap_err().to_string();
        assert!(err.contains(what), "{what}: {err}");
    }
    let err = "jog".parse::<MotionKind>().unwrap_err().to_string();
    assert!(err.contains("jog") && err.contains("heldout"), "{err}");
}

#[test]
fn cli_writes_motion_smpl_params_and_previews() {
    let dir = Scratch::new("cli");
    let out = dir.0.join("motion.npz");
    let sp = dir.0.join("smpl_params.npz");
    let pv = dir.0.join("preview");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(["synth", "motion", "--model"])
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/body/makehuman-test.npz"))
        .args([
            "--kind",
            "turn",
            "--frames",
            "12",
            "--preview-frames",
            "2",
            "--preview-size",
            "64",
        ])
        .arg("--out")
        .arg(&out)
        .arg("--smpl-params")
        .arg(&sp)
        .arg("--preview")
        .arg(&pv)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let seq = load_motion(&out, model()).unwrap();
    assert_eq!(seq.frame_count(), 12);
    let back = smplx_to_model(&load_smpl_params(&sp).unwrap(), model()).unwrap();
    assert_eq!(back.global_orient(), seq.global_orient());
    for name in ["frame000000_front.png", "frame000011_side.png"] {
        let img = image::open(pv.join(name)).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (64, 64));
        // The body is drawn: a good share of non-black pixels.
        let lit = img.pixels().filter(|p| p.0.iter().any(|&c| c > 20)).count();
        assert!(lit > 200, "{name}: {lit} lit pixels");
    }
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args([
            "synth",
            "motion",
            "--model",
            "assets/body/makehuman-test.npz",
            "--kind",
            "jog",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("jog"));
}
